"""identify end to end: hand-written recordings, refusals, results written and read back."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hneuro.identification import identify, write_identification
from hneuro.io.errors import ConfigError
from hneuro.io.recording import read_recording, write_recording
from hneuro.io.subject import load_subject
from tests.conftest import model_subject_toml
from tests.identification import synthetic as sy


@pytest.fixture(scope="module")
def motors_only(truth, tmp_path_factory):
    """A recording written by hand: a CSV and a JSON with one motors block only."""
    rec = sy.simulate(truth, motors_s=25, stimulation_s=0, fatigue_s=0)
    folder = tmp_path_factory.mktemp("hand")
    cols = ["t_s", "q_hip_rad", "q_knee_rad", "q_ankle_rad", "v_hip_rad_s", "v_knee_rad_s",
            "v_ankle_rad_s", "u_hm", "u_kf", "u_ke", "u_km", "u_pf", "u_df"]
    table = np.hstack([rec.t[:, None], rec.q, rec.v, rec.u])
    lines = [",".join(cols)] + [",".join(f"{x:.9g}" for x in row) for row in table]
    (folder / "recording.csv").write_text("\n".join(lines) + "\n")
    meta = {"format": 1, "rate_hz": 100.0, "blocks": [
        {"name": "rest", "kind": "rest", "start_s": 0.0, "end_s": 1.0},
        {"name": "swing", "kind": "motors", "start_s": 1.0, "end_s": 26.0,
         "excites": ["segments.thigh.mass_kg", "passive.scale"]}]}
    (folder / "recording.json").write_text(json.dumps(meta))
    return folder


def test_hand_written_motors_only(prior, truth, motors_only):
    ident = identify(prior, read_recording(motors_only))
    m = ident.estimate("segments.thigh.mass_kg")
    assert m.estimate == pytest.approx(truth.segments["thigh"].mass_kg, rel=0.10)
    for g in ("kf", "ke", "pf", "df"):  # no stimulation: the prior, not identifiable
        e = ident.estimate(f"muscles.{g}.tau_max_Nm")
        assert not e.identifiable and e.estimate == e.prior
        assert ident.subject.muscles[g] == prior.muscles[g]
    assert not ident.estimate("fes_delay_s").identifiable


def _claiming(rec, *keys):
    """``rec`` with its motors block claiming to excite ``keys``."""
    return dataclasses.replace(rec, blocks=(rec.blocks[0], dataclasses.replace(
        rec.blocks[1], excites=keys)))


def test_claim_without_information_is_refused(prior, motors_only):
    with pytest.raises(ConfigError, match="did not excite what it claims"):
        identify(prior, _claiming(read_recording(motors_only), "muscles.kf.tau_max_Nm"))


def test_unknown_key_and_no_motors_block(prior, motors_only):
    rec = read_recording(motors_only)
    with pytest.raises(ConfigError, match="not a subject key"):
        identify(prior, _claiming(rec, "segments.thigh.mass"))
    rest = dataclasses.replace(rec, blocks=(dataclasses.replace(rec.blocks[1], kind="rest",
                                                                 excites=()),))
    with pytest.raises(ConfigError, match="no motors block"):
        identify(prior, rest)


def test_model_subject_keeps_rigid_prior(motors_only, tmp_path):
    """A [model] subject (its own URDF) has no mass keys: the rigid body stays the URDF's."""
    path = model_subject_toml(tmp_path / "model.toml")
    ident = identify(load_subject(path), read_recording(motors_only))
    assert any("not identified" in n for n in ident.notes)
    masses = [e for e in ident.estimates if e.key.startswith("segments.")]
    assert masses and all(not e.identifiable and e.prior is None for e in masses)
    assert ident.estimate("passive.scale").identifiable


def test_written_result_reads_back(full_identification, tmp_path):
    out = write_identification(tmp_path / "ident", full_identification)
    back = load_subject(out / "subject.toml")
    assert dataclasses.replace(back, file=None) == full_identification.subject
    text = (out / "subject.toml").read_text()
    assert "fes_delay_s = " in text
    data = json.loads((out / "identification.json").read_text())
    assert data["fes_delay_s"] == pytest.approx(full_identification.fes_delay_s)
    assert {e["key"] for e in data["estimates"]} >= {"segments.thigh.mass_kg", "fes_delay_s"}


def test_written_recording_round_trip(full_recording, tmp_path):
    back = read_recording(write_recording(tmp_path / "rec", full_recording))
    assert [b.excites for b in back.blocks] == [b.excites for b in full_recording.blocks]
