"""Jinja templates of LIGGGHTS decks and YADE scripts (package data)."""
from importlib.resources import files


def template_dir():
    """Folder holding the templates, for an editable or a normal install."""
    return files(__name__)
