"""``hneuro plot`` and ``hneuro view`` on run folders: outputs, and status 2 on bad folders."""

from __future__ import annotations

import shutil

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
