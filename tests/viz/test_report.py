"""report.html: the printed summary and every figure, one file that opens offline."""

from __future__ import annotations

import base64
import html
import re

import pytest

from hneuro.io.sessionfolder import read_session
from hneuro.viz import report
from hneuro.viz.plots import PLOT_FILES, plot_run
from hneuro.viz.rundata import load_run
from hneuro.viz.session_figures import SESSION_FILES, plot_session
from hneuro.viz.summary import run_summary_text, session_summary_text

IMG = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)" alt="([^"]*)">')


def _check_offline(text: str) -> None:
    assert "<script" not in text.lower()
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"<link|@import|url\(", text)


@pytest.fixture(scope="module")
def run_out(synthetic_run_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, plot_run(load_run(synthetic_run_dir), out)


def test_run_report_embeds_every_png_once(run_out):
    out, paths = run_out
    pngs, page = paths[:-1], paths[-1]
    assert page == out / report.REPORT_FILE and [p.name for p in pngs] == list(PLOT_FILES)
    text = page.read_text()
    _check_offline(text)
    found = IMG.findall(text)
    assert len(found) == len(pngs) == text.count("<img")
    for (data, alt), png in zip(found, pngs, strict=True):
        assert base64.b64decode(data) == png.read_bytes()  # the very file, in this order
        assert alt  # a caption, read aloud by a screen reader


def test_run_report_holds_the_printed_summary(run_out, synthetic_run_dir):
    text = run_out[1][-1].read_text()
    summary = load_run(synthetic_run_dir).summary
    assert f"<pre>{html.escape(run_summary_text(summary))}</pre>" in text
    assert "<title>Swing of example: robust ZCBF, Ipopt</title>" in text


def test_session_report(synthetic_session_dir, tmp_path):
    session = read_session(synthetic_session_dir)
    paths = plot_session(session, tmp_path)
    text = paths[-1].read_text()
    _check_offline(text)
    found = IMG.findall(text)
    assert [p.name for p in paths[:-1]] == list(SESSION_FILES) and len(found) == 3
    for (data, _), png in zip(found, paths[:-1], strict=True):
        assert base64.b64decode(data) == png.read_bytes()
    assert html.escape(session_summary_text(session.summary, session.steps)) in text


def test_text_is_escaped(tmp_path, run_out):
    png = run_out[1][0]
    page = report.write_report(tmp_path, "a <b> & c", "x < y & <script>", [png],
                               {png.name: 'say "hi"'})
    text = page.read_text()
    _check_offline(text)
    assert "a &lt;b&gt; &amp; c" in text and "x &lt; y &amp; &lt;script&gt;" in text
    assert 'alt="say &quot;hi&quot;"' in text
