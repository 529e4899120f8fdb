"""``calibrate``: a protocol run on a simulated person through the device's loop. Short protocols
written here keep each test a few seconds; the bundled default's 3 minutes are timed, not tested.

On the extreme people — the weakest, slowest and most delayed, and the strongest and quickest —
every command stays within its bounds at every sample and the joints within their ranges; a
protocol whose stimulation drives a joint out of its range less the margin stops stimulation;
the recording round-trips through its files."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import Mismatch
from hneuro.io.protocol import load_protocol
from hneuro.io.recording import TAU_COLUMNS, read_recording, write_recording
from hneuro.io.scenario import Scenario, SensingSpec
from hneuro.io.subject import load_subject
from hneuro.model.actuation import actuator_bounds
from hneuro.model.layout import ACTUATOR
from hneuro.model.system import Neuroprosthesis
from hneuro.sim.calibration import calibrate, joint_ranges, plan

# 1 + 4 + 8 + 10 + 6 + 1 = 30 s at a 4 ms plant step: about 6 s to simulate
SHORT = """
[protocol]
name = "short"
plant_dt_s = 0.004
start_posture_deg = [20.0, 30.0, 15.0]
[rest]
start_s = 1.0
end_s = 1.0
[motors]
duration_s = 4.0
ramp_s = 1.0
frequencies_hz = [0.3, 0.7, 1.3]
[stimulation]
duration_s = 8.0
[fatiguing]
duration_s = 10.0
bout_s = 4.0
recovery_s = 6.0
test_every_s = 6.0
"""
NOISE = SensingSpec(q_noise_rad=0.002, dq_noise_rad_s=0.02, delay_s=0.004)
WEAKEST = Scenario(fes_delay_s=0.05, sensing=NOISE,
                   mismatch=Mismatch(tau_max_scale=0.5, T_act_scale=2.0, T_f_scale=0.33))
STRONGEST = Scenario(fes_delay_s=0.0, sensing=NOISE,
                     mismatch=Mismatch(tau_max_scale=1.5, T_act_scale=0.5, T_f_scale=3.0))


@pytest.fixture(scope="module")
def subject():
    return load_subject("example")


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("protocol") / "short.toml"
    path.write_text(SHORT)
    return load_protocol(path)


@pytest.fixture(scope="module", params=["weakest", "strongest"])
def extreme(request, subject, short):
    sc = WEAKEST if request.param == "weakest" else STRONGEST
    return sc, calibrate(subject, scenario=sc, protocol=short, seed=3, motor_torque=True,
                         progress=False)


def test_commands_within_bounds_and_joints_within_range(extreme, subject, short):
    _, rec = extreme
    lo, hi = actuator_bounds()
    assert np.all(rec.u >= lo) and np.all(rec.u <= hi)
    q_lo, q_hi = joint_ranges(Neuroprosthesis(subject))
    assert np.all(rec.q >= q_lo - 0.02) and np.all(rec.q <= q_hi + 0.02)  # measured: noise
    assert rec.meta["safety"]["stimulation_stopped"] is None  # the protocol was run to its end
    assert rec.duration_s == pytest.approx(short.duration_s - 1 / short.rate_hz)
    assert rec.rate_hz == pytest.approx(short.rate_hz)


def test_the_recording_follows_the_protocol(extreme, short):
    sc, rec = extreme
    blocks = {b.name: b for b in rec.blocks}
    fes = rec.u[:, [ACTUATOR[g] for g in ("kf", "ke", "pf", "df")]]
    motors = rec.u[:, [ACTUATOR["hm"], ACTUATOR["km"]]]
    quiet = blocks["motors"].mask(rec.t) | blocks["rest"].mask(rec.t)
    assert not fes[quiet].any()  # no stimulation at rest nor in the motors-only block
    assert fes[blocks["stimulation"].mask(rec.t)].any(axis=0).all()  # every muscle pulsed
    assert fes[blocks["fatigue"].mask(rec.t)].any(axis=0).all()
    assert np.abs(motors).max() > 0  # the PD holds and tracks
    # the torque the motors exert is recorded, as κ × activation of the person's plant
    assert rec.motor_torque is not None and np.abs(rec.motor_torque).max() > 1.0
    sim = rec.meta["simulation"]
    # the delay as the plant resolved it, to its step
    assert sim["fes_delay_s"] == pytest.approx(sc.fes_delay_s, abs=short.plant_dt_s / 2 + 1e-9)
    assert sim["mismatch"]["tau_max_scale"] == sc.mismatch.tau_max_scale
    assert rec.meta["protocol"]["name"] == "short"
    assert rec.meta["protocol"]["settings"]["fatiguing"]["bout_s"] == 4.0


def test_the_recording_round_trips(extreme, tmp_path):
    _, rec = extreme
    folder = write_recording(tmp_path / "rec", rec)
    back = read_recording(folder)
    np.testing.assert_allclose(back.t, rec.t)
    np.testing.assert_allclose(back.q, rec.q)
    np.testing.assert_allclose(back.v, rec.v)
    np.testing.assert_allclose(back.u, rec.u)
    np.testing.assert_allclose(back.motor_torque, rec.motor_torque)
    assert back.blocks == rec.blocks
    assert back.meta["safety"] == rec.meta["safety"]
    assert back.meta["protocol"]["settings"] == rec.meta["protocol"]["settings"]
    header = (folder / "recording.csv").read_text().splitlines()[0].split(",")
    assert list(TAU_COLUMNS) == header[-2:]


def test_no_torque_columns_without_sensors(subject, tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text("[protocol]\nplant_dt_s = 0.005\n[rest]\nstart_s = 1.0\nend_s = 0.0\n"
                    "[motors]\nduration_s = 0.0\n[stimulation]\nduration_s = 0.0\n"
                    "[fatiguing]\nduration_s = 0.0\nrecovery_s = 0.0\n")
    rec = calibrate(subject, protocol=path, progress=False)
    assert rec.motor_torque is None and [b.name for b in rec.blocks] == ["rest"]
    assert rec.meta["protocol"]["file"] == str(path)


def test_a_joint_leaving_its_range_stops_stimulation(subject, tmp_path):
    """Strong plantar-flexor pulses with the ankle unopposed: the ankle reaches its range less
    the margin, and stimulation stops for the rest of the protocol."""
    path = tmp_path / "unsafe.toml"
    path.write_text("[protocol]\nplant_dt_s = 0.004\n[rest]\nstart_s = 0.5\nend_s = 0.5\n"
                    "[motors]\nduration_s = 0.0\n"
                    "[stimulation]\nduration_s = 8.0\nmuscles = [\"pf\", \"kf\"]\n"
                    "[stimulation.level]\npf = 0.8\nkf = 0.3\n"
                    "[fatiguing]\nduration_s = 0.0\nrecovery_s = 0.0\n")
    rec = calibrate(subject, protocol=path, progress=False)
    stop = rec.meta["safety"]["stimulation_stopped"]
    assert stop is not None and stop["joint"] == "ankle" and stop["block"] == "stimulation"
    assert stop["angle_deg"] > stop["range_deg"][1] - stop["margin_deg"]
    after = rec.t >= stop["t_s"]
    fes = rec.u[:, [ACTUATOR[g] for g in ("kf", "ke", "pf", "df")]]
    assert fes[~after].any() and not fes[after].any()  # kf's pulse at 3 s never comes
    assert np.abs(rec.u[after][:, ACTUATOR["hm"]]).max() > 0  # the motors still hold
    _, q_hi = joint_ranges(Neuroprosthesis(subject))
    assert rec.q[:, 2].max() < q_hi[2] + np.radians(3.0)  # stopped before the limit, or near


def test_a_posture_or_multisine_outside_the_range_is_refused(subject, tmp_path):
    path = tmp_path / "far.toml"
    path.write_text("[protocol]\nstart_posture_deg = [20.0, 2.0, 0.0]\n")
    with pytest.raises(ConfigError, match="protocol.start_posture_deg: the knee at 2°"):
        calibrate(subject, protocol=path, progress=False)
    path.write_text("[motors]\namplitude_deg = [25.0, 40.0]\n")
    with pytest.raises(ConfigError, match="motors.amplitude_deg: the knee would swing over"):
        calibrate(subject, protocol=path, progress=False)


def test_the_multisine_peaks_at_its_amplitude(short):
    pl = plan(short)
    dev = np.abs(pl.q_d - np.array(short.start_posture_rad)[:2]).max(axis=0)
    amp = np.array(short.motors.amplitude_rad)
    assert np.all(dev <= amp + 1e-12) and np.all(dev > 0.6 * amp)  # the ramps may cut the peak
    assert pl.bout.any() and (pl.fes[pl.bout] > 0).all()  # every fatigued muscle in each bout


def test_the_person_is_another_subject_and_the_device_keeps_its_own(subject, tmp_path):
    """``person``: the plant is that subject (× the scenario's mismatch); the device's motors
    and gravity model stay the subject's, and the meta says who was simulated."""
    path = tmp_path / "rest.toml"
    path.write_text("[protocol]\nplant_dt_s = 0.005\nmotor_torque_sensors = true\n"
                    "[rest]\nstart_s = 1.0\nend_s = 0.0\n[motors]\nduration_s = 0.0\n"
                    "[stimulation]\nduration_s = 0.0\n[fatiguing]\nduration_s = 0.0\n"
                    "recovery_s = 0.0\n")
    small = load_subject("small")
    own = calibrate(subject, protocol=path, progress=False)
    other = calibrate(subject, person=small, protocol=path, progress=False)
    assert own.motor_torque is not None  # the protocol's torque sensors
    assert own.meta["subject"] == other.meta["subject"] == subject.name
    assert other.meta["simulation"]["person"].startswith("small")
    assert not np.allclose(own.q, other.q)  # another leg hangs differently under the same PD
