"""``report.html``: a run's or a session's printed summary and every figure in one file.

The file opens offline in any browser and can be mailed on its own: each PNG is embedded as a
``data:image/png;base64`` URI, the style is inline, and there is no script and no link to fetch.
:func:`hneuro.viz.plots.plot_run` and :func:`hneuro.viz.session_figures.plot_session` write it
beside their PNGs, so ``hneuro run``, ``hneuro walk`` and ``hneuro plot`` share one code path.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from pathlib import Path

from hneuro.io.atomic import write_text_atomic
from hneuro.io.sessionfolder import SessionFolder
from hneuro.viz.plots import PLOT_CAPTIONS
from hneuro.viz.rundata import RunData, controller_words
from hneuro.viz.summary import run_summary_text, session_summary_text

REPORT_FILE = "report.html"

_STYLE = """
* { box-sizing: border-box; }
body { font-family: system-ui, sans-serif; margin: 1.5em auto; padding: 0 1em; max-width: 70em;
       color: #222; }
pre { background: #f4f4f4; padding: 0.8em 1em; border-left: 4px solid #1f77b4;
      white-space: pre-wrap; font-size: 0.95em; }
figure { margin: 1.5em 0; }
img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; }
.where { color: #777; font-size: 0.85em; }
"""


def data_uri(png: str | Path) -> str:
    """The PNG file ``png`` as a ``data:image/png;base64,…`` URI."""
    return "data:image/png;base64," + base64.b64encode(Path(png).read_bytes()).decode("ascii")


def report_html(title: str, summary: str, figures: Sequence[tuple[Path, str]],
                where: str = "") -> str:
    """The report's HTML: ``title``, the ``summary`` text as printed, then each figure
    (path of its PNG, caption) as an embedded image; ``where`` names the folder."""
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             f"<title>{html.escape(title)}</title>", f"<style>{_STYLE}</style>", "</head>",
             "<body>", f"<h1>{html.escape(title)}</h1>"]
    if where:
        parts.append(f'<p class="where">{html.escape(where)}</p>')
    parts.append(f"<pre>{html.escape(summary)}</pre>")
    for png, caption in figures:
        text = html.escape(caption)
        parts += ["<figure>", f'<img src="{data_uri(png)}" alt="{text}">',
                  f"<figcaption>{html.escape(Path(png).name)}: {text}</figcaption>",
                  "</figure>"]
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_report(out_dir: str | Path, title: str, summary: str, pngs: Sequence[Path],
                 captions: Mapping[str, str], where: str = "") -> Path:
    """Write :data:`REPORT_FILE` into ``out_dir`` (atomically); captions by PNG file name."""
    figures = [(Path(p), captions.get(Path(p).name, "")) for p in pngs]
    return write_text_atomic(Path(out_dir) / REPORT_FILE,
                             report_html(title, summary, figures, where))


def write_run_report(run: RunData, pngs: Sequence[Path], out_dir: str | Path) -> Path:
    """One swing's report: :func:`run_summary_text` and its figures."""
    words = controller_words(run.summary)
    title = f"Swing of {run.summary.get('subject', run.path.name)}" + \
        (f": {words}" if words else "")
    return write_report(out_dir, title, run_summary_text(run.summary), pngs, PLOT_CAPTIONS,
                        where=f"Run folder: {run.path}")


def write_session_report(session: SessionFolder, pngs: Sequence[Path],
                         captions: Mapping[str, str], out_dir: str | Path) -> Path:
    """A walking session's report: :func:`session_summary_text` and the session figures."""
    words = controller_words(session.summary)
    title = f"Walking session of {session.summary.get('subject', session.root.name)}" + \
        (f": {words}" if words else "")
    return write_report(out_dir, title, session_summary_text(session.summary, session.steps),
                        pngs, captions, where=f"Session folder: {session.root}")
