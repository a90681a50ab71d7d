"""Output folders granseg makes, and the manifest that says what in them granseg wrote.

Every output folder (a run directory, a demo, a cross-check, a benchmark or analysis folder) holds
`granseg-manifest.json`, listing the names directly inside it that granseg wrote: files, and folders it made.
A folder granseg made for its own or an engine's output (input/, frames/, vtk/, dump/, ...) belongs to granseg
whole; one that is itself an output folder (a run inside a demo) has its own manifest and is checked the same way.

The rules, applied by `claim` before anything is written:
- `--out` must be a new folder, an empty folder, or a folder with a manifest; a folder holding anything granseg
  did not write is refused, with or without --overwrite;
- --overwrite removes only what the manifest lists;
- the working directory, its parents, the home folder and / are refused (`--out .`, `--out ~` mistakes), and
  so is a path that is, or lies under, an existing file.

`note_written(path)` adds a file or folder that granseg writes to the manifest of the output folder it lies in
(no-op outside output folders), so later --overwrite knows it.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import tempfile
import threading
from pathlib import Path

from .errors import OutputDirError

MANIFEST = "granseg-manifest.json"
FORMAT = "granseg-manifest/1"
_lock = threading.RLock()


def _default_mode():
    # mkstemp makes files 0600; granseg's outputs get the user's normal permissions (0666 less the umask)
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


FILE_MODE = _default_mode()


def atomic_write_bytes(path, data, note=True):
    """Write bytes to `path` through a temporary file in the same folder and an atomic rename. note: list the file
    in the manifest of the output folder it lies in (granseg.outdir)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    if note:
        note_written(path)


def now_iso():
    """The current UTC time, ISO 8601 to the second (records and manifests)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _is_granseg_temp(name):
    # atomic writes go through ".<name>.<random>.tmp" (and ".<name>.tmp.vtu" for meshio) next to the target
    return name.startswith(".") and (".tmp" in name)


def read_manifest(path):
    """The manifest of folder `path` as a dict, or None if it has none (or an unreadable one)."""
    p = Path(path) / MANIFEST
    try:
        d = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("format") != FORMAT or not isinstance(d.get("entries"), dict):
        return None
    return d


def _write_manifest(path, d):
    atomic_write_bytes(Path(path) / MANIFEST, json.dumps(d, indent=1, sort_keys=True).encode(), note=False)


def foreign_entries(path):
    """Paths below output folder `path` that granseg did not write (relative to `path`), checking child output
    folders recursively. A folder without a manifest is all foreign (every entry)."""
    path = Path(path)
    man = read_manifest(path)
    entries = man["entries"] if man else {}
    out = []
    for child in sorted(path.iterdir()):
        name = child.name
        if name == MANIFEST or _is_granseg_temp(name):
            continue
        kind = entries.get(name)
        if kind is None:
            out.append(name)
        elif kind == "dir" and child.is_dir() and not child.is_symlink() and read_manifest(child) is not None:
            out.extend(f"{name}/{sub}" for sub in foreign_entries(child))
        elif kind == "dir" and not child.is_dir():
            out.append(name)
    return out


def _older_granseg_output(path):
    """True for a folder that looks like granseg output from before manifests (a run record or a demo report)."""
    rec = Path(path) / "record.json"
    try:
        if rec.is_file() and json.loads(rec.read_text()).get("format", "").startswith("granseg-run/"):
            return True
    except (OSError, ValueError, AttributeError):
        pass
    return (Path(path) / "report.html").is_file() and "granseg" in (Path(path) / "report.html").read_text(
        errors="replace")[:2000]


def _refuse_special(path, option):
    cwd = Path.cwd().resolve()
    real = path.resolve()
    home = Path.home().resolve()
    if real == home or real == Path(real.anchor):
        raise OutputDirError(f"{option} {path} is the home folder or the file-system root -- fix: give a new "
                             f"folder below it, e.g. {option} runs/my-run")
    if real == cwd or real in cwd.parents:
        raise OutputDirError(f"{option} {path} is the working directory or one of its parents; granseg will not "
                             f"write into (or clear) it -- fix: give a new folder, e.g. {option} runs/my-run")
    for p in [path, *path.parents]:
        if p.exists() and not p.is_dir():
            what = "is an existing file" if p == path else f"lies under the existing file {p}"
            raise OutputDirError(f"{option} {path} {what} -- fix: give a folder path that is not a file")


def _shown(names):
    """The first few of `names` for a message."""
    return ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")


def check_claim(path, *, option="--out", overwrite=False, busy_file=None):
    """Check that folder `path` can be claimed (see `claim`) without writing anything; returns its absolute path.

    busy_file: a name (e.g. "record.json") whose presence means the folder already holds a result, which only
    --overwrite may replace."""
    path = Path(os.path.expanduser(str(path))).absolute()
    _refuse_special(path, option)
    if not path.exists():
        parent = next(p for p in path.parents if p.exists())
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputDirError(f"{option} {path}: cannot create it, {parent} is not writable -- fix: choose a "
                                 "folder you can write to")
        return path
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputDirError(f"{option} {path} is not writable -- fix: choose a folder you can write to")
    names = [n for n in os.listdir(path) if not _is_granseg_temp(n)]
    if not names:
        return path
    if read_manifest(path) is None:
        shown = _shown(sorted(names))
        if _older_granseg_output(path):
            raise OutputDirError(f"{option} {path} was written by an older granseg that kept no list of its files "
                                 f"({shown}), so granseg cannot tell them from yours and will not clear it -- fix: "
                                 "remove the folder yourself, or give a new folder")
        raise OutputDirError(f"{option} {path} already holds files granseg did not write ({shown}); granseg never "
                             f"writes into or clears such a folder, with or without --overwrite -- fix: give a new "
                             "folder")
    foreign = foreign_entries(path)
    if foreign:
        shown = _shown(foreign)
        raise OutputDirError(f"{option} {path} holds files granseg did not write ({shown}); granseg will not mix "
                             "its output with them, with or without --overwrite -- fix: move them out, or give a "
                             "new folder")
    if busy_file and (path / busy_file).exists() and not overwrite:
        raise OutputDirError(f"{option} {path} already holds a granseg result ({busy_file}) -- fix: choose "
                             "another folder, or pass --overwrite to replace it (only what granseg wrote is "
                             "removed)")
    return path


def claim(path, kind, *, option="--out", overwrite=False, busy_file=None, clear=False):
    """Make or reuse output folder `path` of `kind` ("run", "demo", ...) under the rules of this module; returns
    its absolute Path. clear=True (with overwrite) removes everything its manifest lists first."""
    path = check_claim(path, option=option, overwrite=overwrite, busy_file=busy_file)
    if clear and path.exists() and read_manifest(path) is not None:
        remove_owned(path)
    path.mkdir(parents=True, exist_ok=True)
    with _lock:
        man = read_manifest(path)
        if man is None:
            man = {"format": FORMAT, "kind": kind, "created": now_iso(), "entries": {}}
            _write_manifest(path, man)
    note_written(path)   # a child output folder is listed in its parent's manifest
    watch(path)
    return path


def remove_owned(path):
    """Remove what the manifest of `path` lists (child output folders recursively, after checking them); leaves the
    folder, its manifest emptied. Refuses if anything foreign is there."""
    path = Path(path)
    foreign = foreign_entries(path)
    if foreign:
        raise OutputDirError(f"{path} holds files granseg did not write ({_shown(foreign)}); nothing was "
                             "removed -- fix: move them out first")
    with _lock:
        man = read_manifest(path)
        for name in sorted(man["entries"]):
            p = path / name
            if p.is_symlink() or p.is_file():
                p.unlink()
            elif p.is_dir():
                if read_manifest(p) is not None:
                    remove_owned(p)
                    (p / MANIFEST).unlink()
                    p.rmdir()
                else:
                    shutil.rmtree(p)
        man["entries"] = {}
        _write_manifest(path, man)


def note_written(path, kind=None):
    """Record that granseg wrote (or will write) `path`, a file or folder (`kind` "file" or "dir"; default: what is
    on disk), in the manifest of the nearest output folder above it."""
    path = Path(path).absolute()
    for parent in path.parents:
        if (parent / MANIFEST).is_file():
            rel = path.relative_to(parent).parts
            name = rel[0]
            if name == MANIFEST:
                return
            if len(rel) > 1 or kind is None:
                kind = "dir" if len(rel) > 1 or (parent / name).is_dir() else "file"
            with _lock:
                man = read_manifest(parent)
                if man is not None and man["entries"].get(name) != kind:
                    man["entries"][name] = kind
                    _write_manifest(parent, man)
            return


def out_file(path, option="--out"):
    """Check an output file path named by the user (a figure, a CSV) and make its folder; returns the absolute
    Path. Refused: an existing folder, a path under an existing file, a folder that cannot be written."""
    path = Path(os.path.expanduser(str(path))).absolute()
    if path.is_dir():
        raise OutputDirError(f"{option} {path} is a folder; it needs a file name -- fix: e.g. {option} "
                             f"{path / 'out.png'}")
    for p in path.parents:
        if p.exists() and not p.is_dir():
            raise OutputDirError(f"{option} {path} lies under the existing file {p} -- fix: give a path whose "
                                 "folders are folders")
        if p.exists():
            if not os.access(p, os.W_OK | os.X_OK):
                raise OutputDirError(f"{option} {path}: {p} is not writable -- fix: choose a folder you can write to")
            break
    path.parent.mkdir(parents=True, exist_ok=True)
    return path



_watched = {}   # absolute folder -> names in it when the command started watching


def _names(path):
    try:
        return {n for n in os.listdir(path) if not _is_granseg_temp(n)}
    except OSError:
        return set()


def watch(path):
    """Watch output folder `path`: names that appear in it from now on are granseg's (what this command, or an
    engine it runs, writes there) and `adopt_watched` lists them in its manifest."""
    path = Path(path).absolute()
    with _lock:
        if path not in _watched:
            _watched[path] = _names(path)


def adopt_watched():
    """List in their manifests the names that appeared in watched folders (the CLI calls this when a command
    ends, whatever its outcome), and stop watching them."""
    with _lock:
        items = list(_watched.items())
        _watched.clear()
    for path, before in items:
        if read_manifest(path) is not None:
            for name in sorted(_names(path) - before):
                note_written(path / name)
