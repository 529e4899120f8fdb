"""Calibration protocols: the bundled default loads and lasts at most 3 minutes, every declared key
is read, and every bad value, unknown key or over-long protocol is one ConfigError naming the
file and the key."""

from __future__ import annotations

import math

import pytest

from hneuro.cli import main
from hneuro.io.bundled import bundled_names, resolve_protocol, subject_path
from hneuro.io.errors import ConfigError
from hneuro.io.kinds import WrongKind
from hneuro.io.protocol import MAX_DURATION_S, load_protocol
from hneuro.io.scenario import load_scenario
from hneuro.io.settings import CALIBRATION
from hneuro.io.subject import load_subject


def _write(tmp_path, text: str, name: str = "p.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_bundled_default_loads_within_three_minutes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a name, not a path
    assert bundled_names("calibration") == ("default",)
    p = load_protocol("default")
    assert p.file == resolve_protocol("default") and p.name == "default"
    assert p.duration_s <= MAX_DURATION_S == 180.0
    assert [b.name for b in p.blocks()] == ["rest", "motors", "stimulation", "fatigue",
                                           "recovery", "rest end"]
    assert [b.kind for b in p.blocks()] == ["rest", "motors", "stimulation", "fatigue",
                                           "fatigue", "rest"]
    blocks = p.blocks()
    assert all(a.end_s == b.start_s for a, b in zip(blocks, blocks[1:], strict=False))
    assert blocks[-1].end_s == p.duration_s
    excites = {b.name: set(b.excites) for b in blocks}
    assert excites["rest"] == set()
    assert "segments.thigh.mass_kg" in excites["motors"] and "passive.scale" in excites["motors"]
    assert not any(k.startswith("muscles.") for k in excites["motors"])  # stimulation is off
    for g in ("kf", "ke", "pf", "df"):
        assert {f"muscles.{g}.tau_max_Nm", f"muscles.{g}.T_act_s"} <= excites["stimulation"]
        assert {f"muscles.{g}.T_f_s", f"muscles.{g}.T_r_s"} <= excites["fatigue"]
        assert f"muscles.{g}.T_r_s" in excites["recovery"]
    assert "fes_delay_s" in excites["stimulation"]


def test_the_schema_defaults_are_the_bundled_file():
    """The schema's defaults are the bundled protocol (but plant_dt_s, which only it sets)."""
    p = load_protocol("default")
    for s in CALIBRATION.settings:
        if s.key not in ("protocol.name", "protocol.plant_dt_s"):
            assert p.settings[s.key] == s.default, s.key
    assert set(p.settings) == {s.key for s in CALIBRATION.settings}


def test_an_empty_file_is_the_defaults_and_degrees_become_radians(tmp_path):
    p = load_protocol(_write(tmp_path, "[protocol]\nstart_posture_deg = [10.0, 20.0, 5.0]\n"))
    assert p.name == "p" and p.plant_dt_s is None
    assert p.start_posture_rad == pytest.approx(tuple(map(math.radians, (10.0, 20.0, 5.0))))
    assert p.motors.amplitude_rad == pytest.approx(tuple(map(math.radians, (25.0, 25.0))))
    nested = p.as_dict()
    assert nested["protocol"]["start_posture_deg"] == [10.0, 20.0, 5.0]
    assert nested["stimulation"]["level"]["pf"] == [0.02, 0.06]


def test_every_declared_key_is_accepted(tmp_path):
    """Each key of the schema, written with its default, loads."""
    lines: dict[str, list[str]] = {}
    for s in CALIBRATION.settings:
        if s.default is None:
            continue
        table, _, name = s.key.rpartition(".")
        value = s.default
        text = (repr(value) if not isinstance(value, bool) else str(value).lower())
        text = text.replace("(", "[").replace(")", "]").replace("'", '"')
        lines.setdefault(table, []).append(f"{name} = {text}")
    body = "".join(f"[{t}]\n" + "\n".join(v) + "\n" for t, v in lines.items())
    p = load_protocol(_write(tmp_path, body))
    assert p.duration_s == load_protocol("default").duration_s


@pytest.mark.parametrize("text, key, words", [
    ("[motors]\nduration_s = 100.0\n", "fatiguing.duration_s", "at most 180 s"),
    ("[rest]\nstart_s = 200.0\n", "rest.start_s", "at most 180 s"),
    ("[fatiguing]\nrecovery_s = 80.0\n", "fatiguing.recovery_s", "180"),
    ("[stimulation.level]\npf = 1.5\n", "stimulation.level.pf", "lie in [0, 1]"),
    ("[fatiguing.level]\ndf = -0.1\n", "fatiguing.level.df", "lie in [0, 1]"),
    ("[fatiguing.test_level]\nkf = 2\n", "fatiguing.test_level.kf", "lie in [0, 1]"),
    ("[motors]\nfrequencies_hz = [0.5, 60.0]\n", "motors.frequencies_hz", "Nyquist"),
    ("[protocol]\nrate_hz = 50.0\n[motors]\nfrequencies_hz = [25.0]\n", "motors.frequencies_hz",
     "Nyquist"),
    ("[motors]\nramp_s = 30.0\n", "motors.ramp_s", "half"),
    ("[stimulation]\nduration_s = 1.5\n", "stimulation.duration_s", "no pulse"),
    ("[fatiguing]\nduration_s = 5.0\n", "fatiguing.duration_s", "no bout"),
    ("[fatiguing]\nduration_s = 0.0\n", "fatiguing.recovery_s", "needs a fatigue block"),
    ("[fatiguing]\ntest_every_s = 3.0\n", "fatiguing.test_every_s", "at least one round"),
    ("[stimulation]\nmuscles = [\"kf\", \"hm\"]\n", "stimulation.muscles", "unknown variant"),
    ("[protocol]\nrate_hz = 5.0\n", "protocol.rate_hz", "lie in [20, 1000]"),
    ("[protocol]\nplant_dt_s = 0.01\n", "protocol.plant_dt_s", "lie in"),
    ("[protocol]\nstart_posture_deg = [1.0, 2.0]\n", "protocol.start_posture_deg", "3 numbers"),
    ("[safety]\njoint_margin_deg = 45.0\n", "safety.joint_margin_deg", "lie in [0, 30]"),
    ("[motors]\ndurtion_s = 10.0\n", "motors.durtion_s", "did you mean duration_s"),
    ("[motor]\nduration_s = 10.0\n", "motor", "unknown key"),
    ("[stimulation.level]\nhm = 0.2\n", "stimulation.level.hm", "unknown key"),
])
def test_a_bad_protocol_is_refused_naming_the_key(tmp_path, text, key, words):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_protocol(path)
    assert err.value.key == key, str(err.value)
    assert err.value.file == str(path)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_exactly_three_minutes_is_allowed(tmp_path):
    default = load_protocol("default")
    assert default.duration_s == MAX_DURATION_S  # the default uses all of it
    with pytest.raises(ConfigError, match="rest.end_s: makes the protocol 180.5 s long"):
        load_protocol(_write(tmp_path, "[rest]\nend_s = 2.5\n"))


def test_a_protocol_given_as_another_kind_says_what_it_is(tmp_path):
    path = resolve_protocol("default")
    with pytest.raises(WrongKind, match="is a calibration file, not a subject"):
        load_subject(path)
    with pytest.raises(WrongKind, match="is a calibration file, not a scenario"):
        load_scenario(path)
    with pytest.raises(WrongKind, match="is a subject file, not a calibration"):
        load_protocol(subject_path("example"))


def test_an_unknown_name_lists_the_bundled_protocols(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"not the name of a bundled calibration protocol "
                       r"\(the bundled calibration protocols are default;"):
        load_protocol("nosuch")


def test_hneuro_schema_calibration_lists_every_key(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")
    assert main(["schema", "calibration"]) == 0
    rows = [ln.split()[0] for ln in capsys.readouterr().out.splitlines()[1:] if ln]
    assert rows == [s.key for s in CALIBRATION.settings]
    assert "fatiguing.level.pf" in rows and "stimulation.level.df" in rows
