"""The calibration recording's format: what is written reads back; every bad file is one
ConfigError naming the file and the column or key."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hneuro.io.errors import ConfigError
from hneuro.io.recording import (
    CSV_FILE,
    JSON_FILE,
    REQUIRED,
    Block,
    Recording,
    read_recording,
    write_recording,
)


def _recording(n=200, torque=True) -> Recording:
    t = np.arange(n) * 0.005
    rng = np.random.default_rng(3)
    return Recording(t=t, q=rng.normal(size=(n, 3)), v=rng.normal(size=(n, 3)),
                     u=rng.uniform(0, 1, (n, 6)),
                     blocks=(Block("motors", "motors", 0.0, 0.5, ("segments.thigh.mass_kg",)),
                             Block("rest", "rest", 0.5, float(t[-1]))),
                     motor_torque=rng.normal(size=(n, 2)) if torque else None,
                     meta={"protocol": {"name": "test"}})


def test_a_written_recording_reads_back(tmp_path):
    rec = _recording()
    back = read_recording(write_recording(tmp_path / "cal", rec))
    for name in ("t", "q", "v", "u", "motor_torque"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    assert back.blocks == rec.blocks and back.rate_hz == pytest.approx(200.0)
    assert json.loads((tmp_path / "cal" / JSON_FILE).read_text())["units"]["q_hip_rad"] == "rad"
    assert read_recording(write_recording(tmp_path / "b", _recording(torque=False))
                          ).motor_torque is None


def test_a_hand_written_recording_reads(tmp_path):
    """A lab's own file: written here by hand, not by write_recording."""
    rows = [",".join(REQUIRED)]
    rows += [",".join([f"{0.01 * i:.2f}"] + ["0.1"] * 12) for i in range(60)]
    (tmp_path / CSV_FILE).write_text("\n".join(rows) + "\n")
    (tmp_path / JSON_FILE).write_text(json.dumps({"format": 1, "blocks": [
        {"name": "all", "kind": "motors", "start_s": 0.0, "end_s": 0.59}]}))
    rec = read_recording(tmp_path)
    assert rec.q.shape == (60, 3) and rec.u.shape == (60, 6) and rec.motor_torque is None
    assert rec.rate_hz == pytest.approx(100.0)


def _broken(tmp_path, edit) -> ConfigError:
    folder = write_recording(tmp_path / "cal", _recording())
    edit(folder)
    with pytest.raises(ConfigError) as info:
        read_recording(folder)
    return info.value


def _rewrite_csv(folder, change):
    lines = (folder / CSV_FILE).read_text().splitlines()
    (folder / CSV_FILE).write_text("\n".join(change(lines)) + "\n")


def test_a_missing_column_is_named(tmp_path):
    def drop_u_df(folder):
        _rewrite_csv(folder, lambda ls: [",".join(x.split(",")[:12] + x.split(",")[13:])
                                         for x in ls])
    err = _broken(tmp_path, drop_u_df)
    assert err.key == "u_df" and "column missing" in err.problem


def test_nan_is_named_with_its_row(tmp_path):
    def nan(folder):
        _rewrite_csv(folder, lambda ls: ls[:10] + [",".join(["nan" if i == 4 else x for i, x
                                                             in enumerate(ls[10].split(","))])]
                     + ls[11:])
    err = _broken(tmp_path, nan)
    assert err.key == "v_hip_rad_s" and "row 11" in err.problem


def test_a_gap_and_a_short_recording_are_refused(tmp_path):
    err = _broken(tmp_path, lambda f: _rewrite_csv(f, lambda ls: ls[:50] + ls[60:]))
    assert err.key == "t_s" and "gap" in err.problem
    err = _broken(tmp_path / "2", lambda f: _rewrite_csv(f, lambda ls: ls[:20]))
    assert "too short" in err.problem


def test_a_block_outside_the_recording_or_of_no_kind_is_refused(tmp_path):
    def late(folder):
        meta = json.loads((folder / JSON_FILE).read_text())
        meta["blocks"][1]["end_s"] = 99.0
        (folder / JSON_FILE).write_text(json.dumps(meta))
    assert "outside the recording" in _broken(tmp_path, late).problem

    def kind(folder):
        meta = json.loads((folder / JSON_FILE).read_text())
        meta["blocks"][0]["kind"] = "dance"
        (folder / JSON_FILE).write_text(json.dumps(meta))
    assert _broken(tmp_path / "2", kind).key == "blocks[0].kind"


def test_a_folder_without_a_recording_says_so(tmp_path):
    with pytest.raises(ConfigError, match="not a calibration recording"):
        read_recording(tmp_path)
