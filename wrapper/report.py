"""A single self-contained HTML report page: headings, paragraphs, figures (relative links) and tables."""
from __future__ import annotations

import html
import os
import traceback
from dataclasses import dataclass
from pathlib import Path

from .errors import GransegError
from .rundir import atomic_write_text

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }
h1 { border-bottom: 2px solid #446; } h2 { color: #335; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 3px 8px; text-align: right; } th { background: #eef; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
.note { color: #555; font-size: 0.9em; } .fail { color: #a00; font-weight: bold; } .pass { color: #070; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; }
.failure { border-left: 4px solid #a00; padding: 0.2em 0.8em; margin: 0.8em 0; background: #fff6f6; }
"""


@dataclass
class Failure:
    """One step of a job that failed while the rest went on: what failed, the message, where to look.

    what: the step, e.g. "cross-check: yade run"; message: the error (a GransegError's text, or "internal error:
    ..." for a bug); run_dir / log: the run directory and its engine log when the step had one; detail: the
    traceback of an internal error (for a bug report), else ""."""
    what: str
    message: str
    run_dir: Path | None = None
    log: Path | None = None
    detail: str = ""

    @classmethod
    def of(cls, what, exc, run_dir=None):
        """The Failure of `exc` raised by step `what`; run_dir: the step's run directory, if it made one."""
        if isinstance(exc, GransegError):
            msg, detail = str(exc), ""
        else:   # not a user error: keep the traceback, it is what a bug report needs
            msg = f"internal error: {type(exc).__name__}: {exc}"
            detail = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        rd = Path(run_dir).absolute() if run_dir is not None and Path(run_dir).is_dir() else None
        log = rd / "log.txt" if rd is not None and (rd / "log.txt").is_file() else None
        return cls(what, msg, rd, log, detail)

    @staticmethod
    def reraise_interrupt(exc):
        """Raise KeyboardInterrupt if `exc` was caused by one (e.g. a compiled kernel turning Ctrl-C into a
        SystemError): a step that degrades on failure must still stop on Ctrl-C."""
        seen = set()
        e = exc
        while e is not None and id(e) not in seen:
            if isinstance(e, KeyboardInterrupt):
                raise KeyboardInterrupt from exc
            seen.add(id(e))
            e = e.__cause__ or e.__context__

    def line(self):
        """One line for the terminal: what failed, the first line of the message, the log."""
        first = (self.message.strip().splitlines() or [""])[0]
        where = f" (log: {self.log})" if self.log else (f" (run directory: {self.run_dir})" if self.run_dir else "")
        return f"{self.what} failed: {first}{where}"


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

    def failure(self, f):
        """A Failure as a boxed paragraph: what failed, its log (linked relative to the page), the message."""
        parts = [f"<div class=failure><p class=fail>FAILED: {html.escape(f.what)}</p>"]
        for label, p in (("log", f.log), ("run directory", f.run_dir if f.log is None else None)):
            if p is not None:
                rel = os.path.relpath(Path(p).absolute(), self.out_dir.absolute())
                parts.append(f'<p class=note>{label}: <a href="{html.escape(rel)}">{html.escape(str(p))}</a></p>')
        parts.append(f"<pre>{html.escape(f.message)}</pre>")
        if f.detail:
            parts.append(f"<details><summary>traceback</summary><pre>{html.escape(f.detail)}</pre></details>")
        self.parts.append("".join(parts) + "</div>")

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
