"""The declarations are the loaders: every declared key is accepted and arrives where it should,
every other key is refused, every bad value is one line naming file and key (exit status 2), and
``hneuro schema`` and the configuration page list exactly the declared keys."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hneuro.campaign.spec import load_campaign
from hneuro.cli import main
from hneuro.io.bundled import subject_path
from hneuro.io.errors import ConfigError
from hneuro.io.scenario import load_scenario
from hneuro.io.settings import (
    CAMPAIGN,
    SCENARIO,
    SCHEMAS,
    SUBJECT,
    Removed,
    Schema,
    Setting,
    json_schema,
    markdown_block,
    markdown_table,
    text_table,
)
from hneuro.io.subject import DEFAULT_MUSCLES, load_subject


# ----------------------------------------------------------------------------- writing files
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return f'"{v}"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def _write(path: Path, values: dict[str, object]) -> Path:
    """A TOML file from {dotted key: value}: one [table] per key prefix."""
    tables: dict[str, list[str]] = {}
    for key, v in values.items():
        table, _, name = key.rpartition(".")
        tables.setdefault(table, []).append(f"{name} = {_toml_value(v)}")
    text = "\n".join(tables.pop("", []))
    for table, lines in tables.items():
        text += f"\n[{table}]\n" + "\n".join(lines)
    path.write_text(text + "\n")
    return path


# ----------------------------------------------------------------------------- valid values
def _number(s: Setting):
    d, b = s.default, s.bounds
    candidates = [d * 1.1, d * 0.9] if isinstance(d, int | float) and d else []
    if b is not None and b.lo is not None and b.hi is not None:
        candidates.append(b.lo + 0.37 * (b.hi - b.lo))
    elif b is not None and b.lo is not None:
        candidates.append(b.lo + 0.5)
    candidates.append(0.37)
    for x in candidates:
        x = type(d)(x) if isinstance(d, int) and not isinstance(d, bool) else x
        if x != d and (b is None or b.contains(x)):
            return x
    raise AssertionError(f"no valid non-default value for {s.key}")


def _range(s: Setting):
    b = s.bounds
    if b is not None and b.lo is not None and b.hi is not None:
        return [b.lo + 0.3 * (b.hi - b.lo), b.lo + 0.6 * (b.hi - b.lo)]
    if s.default is not None and s.default[1] > 0:
        return [0.5 * s.default[1], 1.5 * s.default[1]]
    return [10.0, 20.0]


def _valid(s: Setting, tmp_path: Path):
    """A valid value for ``s`` that differs from its default (cross-key rules aside)."""
    k = s.kind
    if k == "number":
        return _number(s)
    if k == "integer":
        x = (s.default if s.default is not None else s.bounds.lo) + 1
        return x if s.bounds is None or s.bounds.contains(x) else x - 2
    if k == "boolean":
        return not s.default
    if k == "string":
        return "someone"
    if k == "choice":
        return next(c for c in s.choices if c != s.default)
    if k == "choice_or_number":  # a number when the default is a choice, else a choice
        return next(c for c in s.choices if c != s.default) if isinstance(s.default, float) \
            else _number(s)
    if k == "vector":
        if s.choices:
            return [s.choices[i % 2 - 1] for i in range(s.length)]  # -1, 1, -1
        return [0.1 * (i + 1) for i in range(s.length)]
    if k == "names":
        return [f"joint_{i}" for i in range(s.length)]
    if k == "rows":
        return [[0.0, -5.0, 40.0, 20.0], [0.5, 20.0, 50.0, 5.0], [1.0, 20.0, 3.0, 0.0]]
    if k == "range":
        return _range(s)
    if k == "subset":
        return [c for c in s.choices if c not in (s.default or ())]
    if k == "paths":
        return [str(subject_path("example"))]
    if k == "integers":
        return [s.bounds.lo + 1, s.bounds.lo + 3]
    if k == "numbers":
        return [0.5, 7.0]
    if k == "values":  # any scenario key's values: gamma_obstacle's here (see SWEPT)
        return [30.0, 100.0]
    raise AssertionError(k)  # "path": the caller writes the file it names


# Values the generic rule would get wrong: a realistic person, the cross-key rules
# (time_limit_s >= duration_s, up_axis != forward_axis), files that must exist.
OVERRIDES = {
    "subject.height_m": 1.68, "subject.mass_kg": 62.0, "swing.time_limit_s": 1.5,
    "controller.sampling_margin_m": 0.001, "model.forward_axis": "y", "model.up_axis": "x",
    "subjects.height_m": [1.6, 1.8], "subjects.mass_kg": [60.0, 80.0],
}


def _everything(schema, tmp_path: Path, keys) -> dict[str, object]:
    values = {}
    for s in schema.settings:
        if s.key not in keys:
            continue
        if s.kind == "path":
            target = _write(tmp_path / f"{s.name}.target", {}) if s.key == "model.urdf" else \
                _write(tmp_path / "scenario_file.toml", {"controller.horizon": 12})
            values[s.key] = target.name
        else:
            values[s.key.replace("<scenario_key>", SWEPT)] = OVERRIDES.get(s.key,
                                                                          _valid(s, tmp_path))
    return values


# ----------------------------------------------------------------------------- where it lands
def _walk(obj, parts):
    for p in parts:
        obj = obj[p] if isinstance(obj, dict) else getattr(obj, p)
    return obj


LANDS = {  # key -> (loaded object -> the value in the file's units)
    "subject.name": lambda s: s.name,
    "subject.height_m": lambda s: s.height_m,
    "subject.mass_kg": lambda s: s.mass_kg,
    "model.urdf": lambda s: s.model.urdf.name,
    "swing.time_limit_s": lambda sc: sc.time_limit_s,
    "disturbance.accel_amplitude_deg_s2":
        lambda sc: float(np.rad2deg(sc.disturbance.accel_amplitude_rad_s2)),
    "disturbance.phase_deg": lambda sc: float(np.rad2deg(sc.disturbance.phase_rad)),
    "plant.dt_int_s": lambda sc: sc.plant_dt_s,
    "plant.fes_delay_s": lambda sc: sc.fes_delay_s,
    "scenario": lambda c: c.scenario_file.name,
    "estimator.identification": lambda sc: Path(sc.estimator.identification).name,
    "subjects.files": lambda c: [str(f) for f in c.subject_files],
}
SWEPT = "controller.gamma_obstacle"  # the scenario key the campaign's [variants] sweeps here


def _landed(schema, loaded, key):
    if schema is CAMPAIGN and key == f"variants.{SWEPT}":
        return sorted({v.settings()[SWEPT] for v in loaded.variants})
    if schema is CAMPAIGN and key == "variants.model":
        return sorted({v.model for v in loaded.variants})
    if schema is CAMPAIGN and key in {d.key for d in loaded.draws}:  # a range over a key
        r = next(d.range for d in loaded.draws if d.key == key)
        return [r.low, r.high]
    if key in LANDS and schema is not CAMPAIGN or key in ("scenario", "subjects.files"):
        return LANDS[key](loaded)
    if schema is CAMPAIGN:  # CampaignSpec fields are named like the keys; ranges are Range
        r = getattr(loaded, key.rpartition(".")[2])
        return [r.low, r.high] if schema[key].kind == "range" else r
    return _walk(loaded, key.split("."))


def _same(got, want) -> bool:
    if isinstance(want, list):
        if isinstance(want[0], str | bool):  # variants: a set of names
            return sorted(got) == sorted(want)
        return len(got) == len(want) and all(_same(g, w) for g, w in zip(got, want, strict=True))
    if isinstance(want, float):
        return math.isclose(got, want, rel_tol=1e-12, abs_tol=1e-15)
    return got == want


def test_the_landing_map_names_declared_keys_only():
    declared = {s.key for schema in SCHEMAS.values() for s in schema.settings}
    assert set(LANDS) <= declared and set(OVERRIDES) <= declared


@pytest.mark.parametrize("schema, loader, keys", [
    (SUBJECT, load_subject, lambda k: not k.startswith("model.")),
    (SUBJECT, load_subject, lambda k: not k.startswith("segments.")),  # [model] instead
    # the two readings of the disturbance amplitude exclude each other
    (SCENARIO, load_scenario, lambda k: k != "disturbance.accel_fraction"),
    (SCENARIO, load_scenario, lambda k: k != "disturbance.accel_amplitude_deg_s2"),
    # variants as a list exclude variants as keys (tests/campaign/test_spec.py reads lists)
    (CAMPAIGN, load_campaign, lambda k: k != "variants.list"),
], ids=["subject-template", "subject-model", "scenario", "scenario-accel-fraction", "campaign"])
def test_every_declared_key_is_accepted_and_arrives(tmp_path, schema, loader, keys):
    chosen = {s.key for s in schema.settings if keys(s.key)}
    values = _everything(schema, tmp_path, chosen)
    loaded = loader(_write(tmp_path / "all.toml", values))
    assert len(values) == len(chosen) > 10
    for key, want in values.items():
        default = schema["variants.<scenario_key>" if key == f"variants.{SWEPT}" else key].default
        assert not _same(default, want) if default is not None else True, key
        got = _landed(schema, loaded, key)
        assert _same(got if not isinstance(got, tuple) else list(got), want), (key, got, want)


def test_every_table_refuses_an_unknown_key(tmp_path):
    for schema, loader, base in [(SUBJECT, load_subject, {"subject.height_m": 1.7,
                                                          "subject.mass_kg": 70.0}),
                                 (SCENARIO, load_scenario, {}),
                                 (CAMPAIGN, load_campaign, {"trials": 1, "subjects.files":
                                                            [str(subject_path("example"))]})]:
        tables = {s.key.rpartition(".")[0] for s in schema.settings} - {"model"}
        for table in sorted(tables):
            key = f"{table}.bogus" if table else "bogus"
            path = _write(tmp_path / "u.toml", {**base, key: 1.0})
            with pytest.raises(ConfigError) as err:
                loader(path)
            assert err.value.key == key and err.value.problem.startswith("unknown key"), key


def test_unknown_key_suggests_the_declared_one(tmp_path):
    path = _write(tmp_path / "typo.toml", {"controller.gama_obstacle": 3.0})
    with pytest.raises(ConfigError, match="did you mean gamma_obstacle"):
        load_scenario(path)


# ----------------------------------------------------------------------------- removed keys
# The knobs that lost in the research, each "off" by default (their code paths are gone).
REMOVED = ("controller.rti_qp_fallback", "controller.rti_corrections",
           "controller.observer_fade_s", "controller.discrete_robust",
           "controller.discrete_lookahead_s")


def test_a_file_setting_a_removed_key_is_refused_with_what_replaced_it(tmp_path):
    path = _write(tmp_path / "old.toml", {"controller.horizon": 12,
                                          "controller.rti_corrections": 1})
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    e = err.value
    assert e.file == str(path) and e.key == "controller.rti_corrections"
    assert e.problem == ("removed (RTI's correction iterations lost to plain RTI in the "
                         "safety-forms experiments; delete the key)")
    assert str(e) == f"{path}: controller.rti_corrections: {e.problem}"  # one line
    assert "\n" not in str(e)


@pytest.mark.parametrize("key", REMOVED)
def test_every_removed_key_is_refused_as_removed_not_as_a_typo(tmp_path, key):
    """Even at the value it had by default (which the product still computes), and without a
    "did you mean" towards a live key."""
    default = {"controller.rti_qp_fallback": "none", "controller.discrete_robust": False}
    path = _write(tmp_path / "old.toml", {key: default.get(key, 0)})
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == key and err.value.problem.startswith("removed (")
    assert err.value.problem.endswith("; delete the key)") and "did you mean" not in str(err.value)
    assert key not in SCENARIO and SCENARIO.removal(key) is not None
    assert SCENARIO.removal("controller.horizon") is None  # a live key was never removed


def test_a_key_cannot_be_declared_and_removed():
    live = Setting("a.b", "number", "1", "a live key", 1.0)
    both = Schema("x", "X file", (live,), removed=(Removed("a.b", "nothing"),))
    with pytest.raises(ValueError, match="a.b is declared and removed"):
        both["a.b"]


def test_schema_lists_the_removed_keys_last():
    text = text_table(SCENARIO).splitlines()
    tail = text[-len(REMOVED):]
    assert [ln.split()[2].rstrip(":") for ln in tail] == list(REMOVED)
    assert all(ln.startswith("# removed ") for ln in tail)
    assert any(ln.startswith("# old spelling ") for ln in text[:-len(REMOVED)])
    md = markdown_table(SCENARIO)
    for key in REMOVED:
        assert f"Removed `{key}`: a file that sets it is refused (" in md
        assert f"| `{key}` |" not in md  # no row of its own: it is not a key any more
    assert md.rindex("Removed `") > md.rindex("Old spelling `")


# ----------------------------------------------------------------------------- bad values
def _bad_values(s: Setting) -> list[tuple[object, str]]:
    """(value, words the error must say) for ``s``, all derived from its declaration."""
    k, b = s.kind, s.bounds
    out: list[tuple[object, str]] = []
    if k in ("number", "integer"):
        out.append(("x", "must be a number" if k == "number" else "must be an integer"))
        out.append((float("nan"), "finite") if k == "number" else (1.5, "integer"))
        num = int if k == "integer" else float  # -1.0 is no integer: a different error
        if b is not None and b.lo is not None:
            out.append((num(b.lo if b.open_lo else b.lo - 1), "must " + b.phrase()))
        if b is not None and b.hi is not None:
            out.append((num(b.hi if b.open_hi else b.hi + 1), "must " + b.phrase()))
    elif k == "boolean":
        out.append((1, "true or false"))
    elif k in ("string", "path", "choice"):
        out.append((3, "non-empty string"))
        if k == "choice":
            out.append(("nope", "must be one of"))
    elif k == "choice_or_number":
        out += [("nope", "must be one of"), (True, "must be one of"), ([1.0], "must be one of"),
                (float("nan"), "finite")]
        if b is not None and b.lo is not None:
            out.append((b.lo if b.open_lo else b.lo - 1.0, "must " + b.phrase()))
        if b is not None and b.hi is not None:
            out.append((b.hi if b.open_hi else b.hi + 1.0, "must " + b.phrase()))
    elif k == "vector":
        out += [([1.0], f"list of {s.length} numbers"), ([float("nan")] * s.length, "finite")]
        if s.choices:
            out.append(([1.0, 0.5, 1.0], "1 or -1"))
    elif k == "names":
        out.append((["a"], f"list of {s.length} names"))
    elif k == "rows":
        out += [([[0.0, 1.0, 2.0]], "rows"),
                ([[0.0, 1, 2, 3], [0.5, 1, 2, 3]], "rising from 0 to 1")]
    elif k == "range":
        out += [("any", "range"), ([float("nan"), 1.0], "finite"), ([2.0, 1.0], "reversed")]
        if b is not None and b.lo is not None:
            low = b.lo if b.open_lo else b.lo - 1
            out.append(([low, b.hi if b.hi is not None else low + 1], "must " + b.phrase()))
    elif k == "subset":
        out += [([], "non-empty list"), (["nope"], "unknown variant"), ([s.choices[0]] * 2,
                                                                        "twice")]
    elif k == "paths":
        out += [([], "non-empty list"), ("a.toml", "list of paths")]
    elif s.key == "variants.list":  # the variants one by one: tables of scenario keys
        out += [(30.0, "non-empty list of tables"), ([30.0], "non-empty list of tables")]
    elif k == "values":  # checked by the swept key's own declaration (gamma_obstacle's)
        out += [(30.0, "non-empty list of values"), ([30.0, 30.0], "twice"),
                ([-1.0], "must be positive")]
    elif k in ("numbers", "integers"):
        out += [([], "non-empty list of numbers"), ([5, 5], "twice")]
        out.append(([2.5], "integer") if k == "integers" else ([float("nan")], "finite"))
        if b is not None and b.lo is not None:
            out.append(([int(b.lo) - 1 if k == "integers" else b.lo - 1.0], "must " + b.phrase()))
    assert out, s.key
    return out


def _cases():
    subject_base = {"subject.height_m": 1.7, "subject.mass_kg": 70.0}
    model_base = {"model.urdf": "leg.urdf", "model.joints": ["a", "b", "c"],
                  "model.endpoint_frame": "toe"}
    campaign_base = {"trials": 1, "subjects.files": [str(subject_path("example"))]}
    for name, schema, base in [("subject", SUBJECT, subject_base), ("scenario", SCENARIO, {}),
                               ("campaign", CAMPAIGN, campaign_base)]:
        for s in schema.settings:
            b = model_base if s.key.startswith("model.") else base
            # a placeholder stands for any scenario key: one of them stands for it here
            key = s.key.replace("<scenario_key>", "controller.gamma_obstacle")
            for value, words in _bad_values(s):
                yield pytest.param(name, b, key, value, words, id=f"{key}={value!r}")


def _cli(kind: str, path: Path, out: Path) -> list[str]:
    if kind == "subject":
        return ["info", str(path)]
    if kind == "scenario":
        return ["run", str(subject_path("example")), "--scenario", str(path), "--out", str(out)]
    return ["campaign", str(path), "--out", str(out)]


@pytest.mark.parametrize("kind, base, key, value, words", list(_cases()))
def test_bad_value_is_one_line_with_file_and_key_and_exit_2(tmp_path, capsys, kind, base, key,
                                                            value, words):
    (tmp_path / "leg.urdf").write_text("<robot/>")  # [model] files only need it to exist
    path = _write(tmp_path / f"{kind}.toml", {**base, key: value})
    code = main(_cli(kind, path, tmp_path / "out"))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{path}: {key}: " in err and words in err, err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- hneuro schema
@pytest.fixture
def wide(monkeypatch):
    """A terminal wide enough for every table on one line per key (the tests below parse
    rows by splitting lines)."""
    monkeypatch.setenv("COLUMNS", "1000")


def _schema_keys(text: str) -> list[str]:
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    assert lines[0].split() == ["key", "type", "unit", "default", "range", "meaning"]
    return [ln.split()[0] for ln in lines[1:]]


@pytest.mark.parametrize("name", list(SCHEMAS))
def test_schema_prints_every_concrete_key_once(capsys, wide, name):
    assert main(["schema", name]) == 0
    keys = _schema_keys(capsys.readouterr().out)
    assert keys == [s.key for s in SCHEMAS[name].settings]
    # one declaration stands for any scenario key: a campaign's [variants]
    placeholders = [k for k in keys if "<" in k]
    assert len(set(keys)) == len(keys)
    assert placeholders == (["variants.<scenario_key>"] if name == "campaign" else [])


def test_schema_shows_each_muscles_own_default(capsys, wide):
    main(["schema", "subject"])
    rows = {ln.split()[0]: ln.split() for ln in capsys.readouterr().out.splitlines() if ln}
    for g, m in DEFAULT_MUSCLES.items():
        assert rows[f"muscles.{g}.T_f_s"][1:4] == ["number", "s", f"{m.T_f_s:g}"]
        assert rows[f"muscles.{g}.tau_max_Nm"][3] == f"{m.tau_max_Nm:g}"
    assert rows["muscles.kf.T_f_s"][3] != rows["muscles.df.T_f_s"][3]  # 50 against 56


def test_schema_without_argument_prints_all_three(capsys):
    assert main(["schema"]) == 0
    out = capsys.readouterr().out
    for schema in SCHEMAS.values():
        assert f"# {schema.title}" in out
    assert "# old spelling obstacle.path_fraction" in out and "disturbance.phase_rad" in out


def test_schema_markdown_prints_every_block(capsys):
    """The markdown form is the configuration page's blocks, one per schema
    (tests/test_docs.py holds the page equal to them)."""
    assert main(["schema", "--format", "markdown"]) == 0
    out = capsys.readouterr().out
    assert out.count("<!-- schema:") == len(SCHEMAS)
    for schema in SCHEMAS.values():
        assert markdown_block(schema) in out


@pytest.mark.parametrize("columns", [40, 60, 80, 100, 150])
def test_schema_fits_the_terminal(capsys, monkeypatch, columns):
    """No line is wider than the terminal unless it is one word (a dotted key longer than the
    terminal); every key still starts a line, and nothing of a row is lost in the wrapping."""
    monkeypatch.setenv("COLUMNS", str(columns))
    for name, schema in SCHEMAS.items():
        assert main(["schema", name]) == 0
        lines = capsys.readouterr().out.splitlines()
        too_wide = [ln for ln in lines if len(ln) > columns and len(ln.lstrip("# ").split()) > 1]
        assert too_wide == [], (name, columns, too_wide[:2])
        starts = {ln.split()[0] for ln in lines if ln and not ln[0].isspace()}
        assert {s.key for s in schema.settings} <= starts
        words = " ".join(lines).split()
        for s in schema.settings:  # every word of its meaning is printed, in order
            it = iter(words)
            assert all(w in it for w in s.meaning.split()), (name, s.key)


def test_a_wide_terminal_gets_one_line_per_key(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")
    assert main(["schema", "scenario"]) == 0
    assert capsys.readouterr().out.rstrip("\n") == text_table(SCENARIO)
    monkeypatch.setenv("COLUMNS", "100")  # the scenario's key column alone is 35 wide
    assert main(["schema", "scenario"]) == 0
    assert len(capsys.readouterr().out.splitlines()) > len(text_table(SCENARIO).splitlines())


def test_schema_json_is_every_key_machine_readable(capsys):
    assert main(["schema", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == list(SCHEMAS)
    for name, schema in SCHEMAS.items():
        assert doc[name] == json_schema(schema)
        rows = {r["key"]: r for r in doc[name]["keys"]}
        assert list(rows) == [s.key for s in schema.settings]
        for s in schema.settings:
            r = rows[s.key]
            assert set(r) >= {"type", "unit", "default", "bounds", "choices", "description"}
            assert r["unit"] == s.unit and r["description"] == s.meaning
            if s.bounds is not None:
                assert (r["bounds"]["min"], r["bounds"]["max"]) == (s.bounds.lo, s.bounds.hi)
    gamma = {r["key"]: r for r in doc["scenario"]["keys"]}["controller.gamma_obstacle"]
    assert gamma["default"] == 30.0 and gamma["bounds"]["min"] == 0 and gamma["bounds"][
        "min_open"] is True
    solver = {r["key"]: r for r in doc["scenario"]["keys"]}["controller.solver"]
    assert solver["choices"] == ["ipopt", "rti"] and solver["default"] in solver["choices"]
    kf = {r["key"]: r for r in doc["subject"]["keys"]}["muscles.kf.T_f_s"]
    assert kf["default"] == DEFAULT_MUSCLES["kf"].T_f_s  # a per-muscle default, resolved
    assert [g["key"] for g in doc["scenario"]["removed"]] == [g.key for g in SCENARIO.removed]
    assert main(["schema", "session", "--format", "json"]) == 0
    assert list(json.loads(capsys.readouterr().out)) == ["session"]


def test_the_markdown_flag_says_what_replaced_it(capsys):
    assert main(["schema", "--markdown"]) == 2
    captured = capsys.readouterr()
    assert captured.err == ("hneuro: error: command line: --markdown: replaced by --format "
                            "markdown\n") and captured.out == ""


def test_old_spellings_reach_the_cli_user_as_one_line_each(tmp_path):
    scenario = tmp_path / "old_scenario.toml"
    scenario.write_text("[obstacle]\npath_fraction = 0.4\ndepth_fraction = 0.5\n")
    spec = _write(tmp_path / "old_spec.toml", {
        "trials": 1, "scenario": scenario.name, "subjects.files": [str(subject_path("example"))],
        "disturbance.phase_rad": [0.0, 6.2832]})
    # --workers with --scheduler fails right after the spec is read: nothing runs
    proc = subprocess.run([sys.executable, "-m", "hneuro.cli", "campaign", str(spec), "--out",
                           str(tmp_path / "out"), "--workers", "1", "--scheduler", "tcp://x:1"],
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.splitlines()
    notes = [ln for ln in lines if ln.startswith("hneuro: note: ")]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(notes) == 3 and len(lines) == 4, proc.stderr
    for old, new in [("obstacle.path_fraction", "obstacle.along_swing"),
                     ("obstacle.depth_fraction", "obstacle.below_path_m"),
                     ("disturbance.phase_rad", "disturbance.phase_deg")]:
        assert any(old in n and new in n for n in notes), (old, proc.stderr)
