"""A single self-contained HTML report page: headings, paragraphs, figures (relative links) and tables."""
from __future__ import annotations

import html
import os
from pathlib import Path

from .rundir import atomic_write_text

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }
h1 { border-bottom: 2px solid #446; } h2 { color: #335; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 3px 8px; text-align: right; } th { background: #eef; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
.note { color: #555; font-size: 0.9em; } .fail { color: #a00; font-weight: bold; } .pass { color: #070; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; }
"""


class Report:
    """Collects sections, then writes `out_dir/report.html`. Figures are linked relative to the page."""

    def __init__(self, title, out_dir):
        self.title = title
        self.out_dir = Path(out_dir)
        self.parts = []

    def heading(self, text, level=2):
        self.parts.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def text(self, text, cls=None):
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{html.escape(text)}</p>")

    def code(self, text):
        self.parts.append(f"<pre>{html.escape(text)}</pre>")

    def figure(self, path, caption=""):
        rel = os.path.relpath(Path(path), self.out_dir)
        self.parts.append(f'<figure><img src="{html.escape(rel)}" alt="{html.escape(caption)}">'
                          f"<figcaption class=note>{html.escape(caption)}</figcaption></figure>")

    def table(self, df, caption="", float_format="{:.4g}"):
        """A pandas DataFrame as an HTML table."""
        if caption:
            self.parts.append(f"<p class=note>{html.escape(caption)}</p>")
        self.parts.append(df.to_html(index=False, float_format=lambda v: float_format.format(v), border=0))

    def write(self):
        self.out_dir.mkdir(parents=True, exist_ok=True)
        body = "\n".join(self.parts)
        page = (f"<!doctype html><html><head><meta charset=utf-8><title>{html.escape(self.title)}</title>"
                f"<style>{_STYLE}</style></head><body><h1>{html.escape(self.title)}</h1>\n{body}\n</body></html>")
        path = self.out_dir / "report.html"
        atomic_write_text(path, page)
        return path
