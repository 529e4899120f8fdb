"""``hneuro plot`` and ``hneuro view`` on run folders: outputs, and status 2 on bad folders."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from hneuro.cli import main


def test_plot_writes_pngs(synthetic_run_dir, tmp_path, capsys):
    out = tmp_path / "png"
    assert main(["plot", str(synthetic_run_dir), "--out", str(out)]) == 0
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert {"toe_path.png", "fatigue.png", "barriers.png"} <= set(pngs)
    assert all((out / p).stat().st_size > 5000 for p in pngs)


def test_view_exports_html(synthetic_run_dir, tmp_path):
    html = tmp_path / "replay.html"
    assert main(["view", str(synthetic_run_dir), "--html", str(html)]) == 0
    text = html.read_text()
    assert "<script" in text and "https://" not in text


def test_view_rejects_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "Traceback" not in err
    assert not (tmp_path / "x.html").exists()


def test_plot_rejects_truncated_trajectory(synthetic_run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(synthetic_run_dir, run)
    csv = run / "trajectory.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(lines[:5] + [lines[5][: len(lines[5]) // 2]]) + "\n")
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err
    assert "trajectory.csv" in err and "Traceback" not in err


def test_view_missing_urdf(synthetic_run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(synthetic_run_dir, run)
    (run / "leg.urdf").unlink()
    assert main(["view", str(run), "--html", str(tmp_path / "x.html")]) == 2
    assert "leg.urdf" in capsys.readouterr().err


def test_plot_writes_the_report_too(synthetic_run_dir, tmp_path, capsys):
    out = tmp_path / "png"
    assert main(["plot", str(synthetic_run_dir), "--out", str(out)]) == 0
    assert f"wrote {out / 'report.html'}" in capsys.readouterr().out.splitlines()
    assert (out / "report.html").read_text().count("data:image/png;base64,") == 5


# --- hneuro run / walk without the closed loop: a stand-in returns a finished folder -------

class _Finished:
    """What ``loop.run()`` / ``walk.run()`` return, as far as the commands use it."""

    def __init__(self, folder, summary):
        self.folder, self.summary = folder, summary

    def save(self, out):
        shutil.copytree(self.folder, out, dirs_exist_ok=True)
        return Path(out)


def _fake_loop(monkeypatch, folder, summary):
    import hneuro.sim.closedloop as closedloop

    class Loop:
        def __init__(self, *args, **kwargs):
            pass

        def run(self, on_step=None):
            return _Finished(folder, summary)

    monkeypatch.setattr(closedloop, "ClosedLoop", Loop)


def test_run_writes_figures_and_report_and_prints_the_summary(synthetic_run_dir, tmp_path,
                                                              monkeypatch, capsys):
    summary = json.loads((synthetic_run_dir / "summary.json").read_text())
    summary |= {"status": "ok", "error": None}  # as the loop records every swing
    _fake_loop(monkeypatch, synthetic_run_dir, summary)
    out = tmp_path / "run"
    assert main(["run", "example", "--out", str(out)]) == 0
    printed = capsys.readouterr()
    lines = printed.out.splitlines()
    assert lines[0].startswith("building the controller for example: ")
    assert lines[1].startswith("simulating the swing (")
    assert lines[2] == "writing figures and report.html …"  # before the seconds of plotting
    assert lines[3].startswith("Swing of example; controller: robust ZCBF, Ipopt")
    assert any(line.startswith("Obstacle: COLLIDED: the toe went") for line in lines)
    assert lines[-1] == f"Folder: {out} (figures and report.html)"
    assert len(lines) - 1 <= 15 and printed.err == ""
    assert {"toe_path.png", "actuation.png", "report.html"} <= {p.name for p in out.iterdir()}


def test_a_diverged_run_keeps_its_error_and_status(synthetic_run_dir, tmp_path, monkeypatch,
                                                   capsys):
    summary = json.loads((synthetic_run_dir / "summary.json").read_text())
    summary |= {"status": "diverged", "reached_target": False,
                "error": "plant state non-finite at control step 9; the run stopped there"}
    _fake_loop(monkeypatch, synthetic_run_dir, summary)
    out = tmp_path / "run"
    assert main(["run", "example", "--out", str(out)]) == 1
    printed = capsys.readouterr()
    assert printed.err == (f"hneuro: error: {summary['error']}; the partial trajectory is in "
                           f"{out}\n")
    assert "Status: STOPPED, diverged" in printed.out
    assert (out / "report.html").is_file()


def test_walk_writes_the_session_report_and_prints_its_summary(synthetic_session_dir, tmp_path,
                                                               monkeypatch, capsys):
    import types

    import hneuro.sim.walk as walk

    walked = types.SimpleNamespace(steps=3, steps_walked=3)

    class Walk:
        def __init__(self, *args, **kwargs):
            pass

        def run(self, seed=None):
            return _Finished(synthetic_session_dir, walked)

    monkeypatch.setattr(walk, "Walk", Walk)
    out = tmp_path / "walk"
    assert main(["walk", "example", "--steps", "3", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("building the controller for example: ")
    assert lines[1] == "walking 3 swings (a progress bar on a terminal) …"
    assert lines[2] == "writing figures and report.html …"
    assert lines[3].startswith("Walking session of example; controller: robust ZCBF, "
                               "real-time SQP (RTI)")
    assert "Swings: 3 of 3 walked, 1.0 s of rest between two." in lines
    assert (out / "report.html").read_text().count("data:image/png;base64,") == 3
    walked.steps = 4  # one swing short: the exit status says so
    assert main(["walk", "example", "--steps", "4", "--out", str(tmp_path / "w2")]) == 1
