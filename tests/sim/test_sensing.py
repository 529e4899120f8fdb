"""What the controller measures and believes in closed loop: delay, noise, estimates."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.io.scenario import Scenario, SensingSpec, override
from hneuro.model.layout import NS, Q, V
from hneuro.sim.closedloop import ClosedLoop
from hneuro.sim.sensing import Sensor

# the defaults with exact measurements and the open-loop estimate (whose exactness these tests
# check; the EKF's: tests/control/test_ekf.py): each test sets the noise and delay it studies
BASE = override(Scenario(), {"controller.horizon": 5, "controller.solver": "rti",
                             "sensing.q_noise_rad": 0.0, "sensing.dq_noise_rad_s": 0.0,
                             "sensing.delay_s": 0.0, "estimator.kind": "open-loop",
                             "controller.margin_kappa": 0.0})


def _samples(t0: int, n: int) -> np.ndarray:
    """Plant samples whose every entry is its sample index (easy to read back)."""
    return np.repeat(np.arange(t0, t0 + n + 1, dtype=float)[:, None], NS, axis=1)


def test_the_sensor_reports_the_state_delay_s_ago():
    sensor = Sensor(SensingSpec(q_noise_rad=0.0, dq_noise_rad_s=0.0, delay_s=0.003), dt_plant=1e-3)
    sensor.reset(np.full(NS, -1.0))
    q, _, _ = sensor.measure()
    assert np.all(q == -1.0)  # before the swing: the initial state
    sensor.record(_samples(0, 20))  # samples 1..20 arrive
    q, dq, late = sensor.measure()
    assert np.all(q == 17.0) and np.all(dq == 17.0)  # three samples late
    no_delay = Sensor(SensingSpec(q_noise_rad=0.0, dq_noise_rad_s=0.0, delay_s=0.0),
                      dt_plant=1e-3)
    no_delay.reset(np.zeros(NS))
    no_delay.record(_samples(0, 20))
    assert np.all(no_delay.measure()[0] == 20.0)


def test_noise_is_reproducible_from_its_seed():
    def draws(seed):
        s = Sensor(SensingSpec(q_noise_rad=0.01, dq_noise_rad_s=0.1, seed=seed), 1e-3)
        s.reset(np.zeros(NS))
        return np.array([np.r_[s.measure()[:2]] for _ in range(5)])
    a, b, c = draws(3), draws(3), draws(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert 0.003 < np.std(a[:, :3]) < 0.03  # q noise at its 0.01 rad scale


@pytest.fixture(scope="module")
def loops(example_subject):
    est = ClosedLoop(example_subject, BASE, compiled=False)
    full = ClosedLoop(example_subject, override(BASE, {"sensing.full_state": True}),
                      compiled=False)
    return est, full


def test_full_state_hands_the_controller_the_true_state(loops):
    r = loops[1].run(progress=False)
    for m in ("kf", "ke", "pf", "df"):
        np.testing.assert_array_equal(r[f"mu_hat_{m}"], r[f"mu_{m}"])
    np.testing.assert_array_equal(r["x_toe_model"], r["x_toe"])
    assert r.summary["full_state"] is True


def test_the_estimate_tracks_the_truth_exactly_only_without_disturbance(loops):
    loops[0].configure(override(BASE, {"disturbance.enabled": False}))
    quiet = loops[0].run(progress=False)
    for m in ("pf", "df"):
        np.testing.assert_allclose(quiet[f"mu_hat_{m}"], quiet[f"mu_{m}"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(quiet["a_hat_df"], quiet["a_df"], rtol=0, atol=1e-9)
    # the Section V disturbance acts on ȧ and μ̇ of the plant only: the estimate drifts
    loops[0].configure(BASE)
    loud = loops[0].run(progress=False)
    assert np.max(np.abs(loud["a_hat_df"] - loud["a_df"])) > 1e-4
    assert loud.summary["full_state"] is False
    drift = np.abs(loud["mu_hat_df"] - loud["mu_df"])
    assert 1e-7 < drift.max() < 0.01  # the disturbance's integral on μ̇, unseen by the model
    assert loud.summary["min_mu_estimated"]["df"] <= loud["mu_hat_df"].min() + 1e-15


def test_the_believed_toe_is_the_controllers_kinematics_of_the_measured_q(example_subject):
    noisy = override(BASE, {"sensing.q_noise_rad": 0.01, "sensing.seed": 2,
                            "disturbance.enabled": False})
    loop = ClosedLoop(example_subject, noisy, compiled=False)
    r = loop.run(progress=False)
    leg = loop.system.leg
    q_true = np.column_stack([r[f"q_{j}"] for j in ("hip", "knee", "ankle")])
    true_toe = np.array([leg.fk(q) for q in q_true])
    np.testing.assert_allclose(np.column_stack([r["x_toe"], r["z_toe"]]), true_toe, atol=1e-9)
    gap = np.hypot(r["x_toe_model"] - r["x_toe"], r["z_toe_model"] - r["z_toe"])
    assert 1e-4 < np.median(gap) < 0.05  # 0.01 rad of joint noise, some mm at the toe
    assert np.all(np.isfinite(r["u_hm"][:-1]))


def test_accel_fraction_scales_with_the_swings_peak_acceleration(example_subject):
    loop = ClosedLoop(example_subject, override(BASE, {"disturbance.accel_fraction": 0.15}),
                      compiled=False)
    s = loop.run(progress=False).summary
    peak = np.rad2deg(loop.reference.peak_acceleration())
    assert s["accel_fraction"] == pytest.approx(0.15)
    assert s["accel_amplitude_deg_s2"] == pytest.approx(0.15 * peak)
    assert 3000 < peak < 3300  # the default 0.7 s swing: ~3100 °/s², so 48.3 °/s² is ~1.5 %


def test_the_measured_state_is_the_sensors(loops):
    """The sensor's q, q̇ slices are what the controller sees (no mixing of the layout)."""
    sensor = loops[0].sensor
    s = np.arange(NS, dtype=float)
    sensor.reset(s)
    q, dq, _ = sensor.measure()
    np.testing.assert_array_equal(q, s[Q])
    np.testing.assert_array_equal(dq, s[V])
