"""Small campaign specs for the tests (N = 10, shared with the closed-loop tests' cache)."""

from __future__ import annotations

from pathlib import Path

from hneuro.io.bundled import subject_path

# Seed 3: none of the first trials opens a slack or fails a QP. At such switching points the
# last-bit differences between processes (ProxQP, see hneuro.campaign.table) can grow and
# change a count, which a cross-process equality test must not depend on.
SPEC = """\
trials = {trials}
seed = 3
scenario = "scenario.toml"
[subjects]
files = ["{subject}"]
[obstacle]
along_swing = [0.4, 0.6]
below_path_m = [0.0, 0.02]
radius_m = [0.03, 0.05]
[disturbance]
accel_amplitude_deg_s2 = [0.0, 48.3]
activation_amplitude = [0.0, 0.025]
frequency_hz = [1.0, 3.0]
phase_deg = [0.0, 360.0]
[variants]
"controller.safety" = {safety}
"controller.fatigue_cbf" = [true]
"controller.solver" = ["rti"]
"""


def write_spec(folder: Path, trials: int = 3, safety=("robust", "nominal"),
               name: str = "spec.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scenario.toml").write_text("[controller]\nhorizon = 10\n")
    path = folder / name
    safety_list = "[" + ", ".join(f'"{s}"' for s in safety) + "]"
    path.write_text(SPEC.format(trials=trials, subject=subject_path("example"),
                                safety=safety_list))
    return path


def assert_same_rows(a: dict, b: dict, rtol: float = 1e-9) -> None:
    """Equal trials: every non-float column exactly, floats to ``rtol`` (ProxQP's vectorized
    sums differ in the last bits between processes), timings ignored."""
    import math

    from hneuro.campaign.table import TIMING_COLUMNS, column_type

    assert set(a) == set(b)
    for k in a:
        if k in TIMING_COLUMNS:
            continue
        if column_type(k) is float and rtol > 0 and a[k] is not None and b[k] is not None:
            assert math.isclose(a[k], b[k], rel_tol=rtol, abs_tol=1e-15), (k, a[k], b[k])
        else:
            assert a[k] == b[k], (k, a[k], b[k])
