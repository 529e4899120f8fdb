"""The exported replay HTML opens from disk in a real (headless) Chromium and draws the leg.

Two Chromium runs on the same file: a screenshot (the WebGL canvas must not be blank) and a DOM
dump, in which meshcat's scene-tree panel (built by the viewer's JavaScript at load time) must
list the leg's links and the obstacle. Software WebGL: ANGLE on SwiftShader.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from hneuro.viz.rundata import load_run
from hneuro.viz.scene import replay

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no chromium binary on PATH (Debian: apt-get install -y chromium)")

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader", "--use-gl=angle", "--use-angle=swiftshader",
         "--window-size=800,600", "--virtual-time-budget=4000"]
TITLE = re.compile(r'<li class="title">([^<]*)</li>')


def _chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={tmp / 'profile'}", *args]
    try:
        return subprocess.run(cmd, capture_output=True, timeout=120, check=False)
    except subprocess.TimeoutExpired as exc:
        # Headless Chromium now and then stays up after writing its screenshot or DOM (one CI
        # run in many, on a loaded machine); what it wrote is what the tests judge.
        return subprocess.CompletedProcess(cmd, -9, exc.stdout or b"", exc.stderr or b"")


@pytest.fixture(scope="module")
def html(synthetic_run_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html") / "replay.html"
    result = replay(load_run(synthetic_run_dir), html_path=out, open_server=False)
    assert result.html_path == out and result.url is None
    return out


def test_html_is_self_contained(html):
    text = html.read_text()
    assert len(text) > 100_000  # the viewer script is inlined
    assert not re.search(r"<script[^>]+src=", text)  # nothing to fetch
    assert "https://" not in text


def test_screenshot_draws_the_leg(html, tmp_path):
    shot = tmp_path / "shot.png"
    proc = _chromium(tmp_path, f"--screenshot={shot}", html.resolve().as_uri())
    assert shot.is_file(), proc.stderr.decode()[-2000:]
    img = mpimg.imread(shot)[..., :3]
    assert img.shape[:2] == (600, 800)
    # the background is a smooth vertical gradient: per row it is one colour. Leg, obstacle
    # and paths break that, so count pixels far from their row's median colour.
    off = np.abs(img - np.median(img, axis=1, keepdims=True)).sum(axis=2) > 0.15
    assert off.mean() > 0.01, "nothing drawn over the background"
    colours = {tuple(c) for c in (img[off] * 8).astype(int)}
    assert len(colours) >= 6, f"too few distinct colours in the drawing: {colours}"
    # the replay has played to its end (4 s of virtual time, a 0.7 s swing): shank and foot wear
    # the last frame's fatigue colour. The synthetic μ_pf ends a quarter of the way from μ₀ to
    # fresh, fatigue_rgb(0.25) = (0.69, 0.25, 0.15): red, not the fresh green they start in
    # (while the colour tracks did not bind, they stayed green)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert ((r > 0.4) & (r > g + 0.2) & (r > b + 0.2)).sum() > 500
    assert ((g > 0.5) & (g > r + 0.2) & (g > b + 0.2)).sum() < 50


def test_every_animation_track_binds(html, tmp_path):
    proc = _chromium(tmp_path, "--enable-logging=stderr", "--v=0", "--dump-dom",
                     html.resolve().as_uri())
    log = proc.stderr.decode()
    assert "CONSOLE" in log  # the page's console is in the log at all (WebGL notes, at least)
    assert "PropertyBinding" not in log, [ln for ln in log.splitlines() if "PropertyBinding" in ln]


def test_dom_scene_tree_has_leg_and_obstacle(html, tmp_path):
    proc = _chromium(tmp_path, "--dump-dom", html.resolve().as_uri())
    titles = TITLE.findall(proc.stdout.decode())
    assert titles, "meshcat's control panel was not built (viewer script failed?)"
    for name in ("leg", "pelvis", "thigh", "shank", "foot", "obstacle", "desired", "actual",
                 "toe", "Animations"):
        assert name in titles, f"{name!r} missing from the scene tree {sorted(set(titles))}"


# --- report.html ----------------------------------------------------------------------------

# The report has no script of its own; a copy of it gets this one, which writes into the DOM
# how many images decoded and the size of each, once the page has loaded.
_PROBE = """<script>
window.addEventListener("load", () => {
  const imgs = [...document.images];
  const drawn = imgs.filter(i => i.complete && i.naturalWidth > 0 && i.naturalHeight > 0);
  document.body.setAttribute("data-drawn", drawn.length + "/" + imgs.length);
  document.body.setAttribute("data-sizes",
                             imgs.map(i => i.naturalWidth + "x" + i.naturalHeight).join(","));
});
</script>
"""


def test_report_draws_every_figure(synthetic_run_dir, tmp_path):
    from hneuro.viz.plots import plot_run

    paths = plot_run(load_run(synthetic_run_dir), tmp_path / "run")
    pngs, report = paths[:-1], paths[-1]
    probe = tmp_path / "probe.html"
    probe.write_text(report.read_text().replace("</body>", _PROBE + "</body>"))
    proc = _chromium(tmp_path, "--dump-dom", probe.resolve().as_uri())
    dom = proc.stdout.decode()
    drawn = re.search(r'data-drawn="(\d+)/(\d+)"', dom)
    assert drawn, f"the probe did not run: {proc.stderr.decode()[-2000:]}"
    assert drawn.groups() == (str(len(pngs)), str(len(pngs)))
    sizes = re.search(r'data-sizes="([^"]*)"', dom).group(1).split(",")
    # each decoded image is its PNG, pixel for pixel in size
    expected = [f"{w}x{h}" for w, h in (mpimg.imread(p).shape[1::-1] for p in pngs)]
    assert sizes == expected
