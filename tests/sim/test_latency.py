"""The device's timing in the loop ([controller] latency): the previous input held for the
latency into each period, deadline misses applying the last plan's next input, and the first
plan prepared before toe-off."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hneuro.io.errors import ConfigError
from hneuro.io.scenario import load_scenario, override
from hneuro.model.plant import Plant
from hneuro.sim.closedloop import ClosedLoop, StepTiming, apply_period, step_timing

# the paper's idealized loop at N = 10, RTI: cheap, and deterministic without latency
PAPER = override(load_scenario("paper"), {"controller.horizon": 10, "controller.solver": "rti"})


@pytest.fixture(scope="module")
def loop(example_subject):
    return ClosedLoop(example_subject, PAPER)


def _swing(loop, settings):
    loop.configure(override(PAPER, settings))
    return loop.run(progress=False)


def test_fixed_and_measured_latency_are_set_with_their_limits():
    assert override(PAPER, {"controller.latency": 0.004}).controller.latency == 0.004
    assert override(PAPER, {"controller.latency": "measured"}).controller.latency == "measured"
    with pytest.raises(ConfigError, match="not shorter than the control step"):
        override(PAPER, {"controller.latency": 0.02})
    with pytest.raises(ConfigError, match="none, measured or a number"):
        override(PAPER, {"controller.latency": "late"})


def test_step_timing_modes():
    dt = 0.02
    assert step_timing("none", dt, 0.005, 0.009, 0.0) == StepTiming(0.005, 0.009, 0.0, False, 0.0)
    assert step_timing(0.004, dt, 0.005, 0.009, 0.0).applied == 0.004
    on_time = step_timing("measured", dt, 0.005, 0.026, 0.0)  # the work overran by 6 ms
    assert not on_time.missed and on_time.applied == 0.005
    assert on_time.late_by_next == pytest.approx(0.006)
    # the next step starts 6 ms late: with 15 ms of latency its command misses the period
    late = step_timing("measured", dt, 0.015, 0.016, on_time.late_by_next)
    assert late.missed and late.applied == dt
    assert late.late_by_next == pytest.approx(0.002)


def test_apply_period_holds_the_previous_input_for_the_latency(example_system):
    s0 = np.zeros(16)
    s0[6:12], s0[12:] = 0.1, 1.0
    u_old, u_new = np.full(6, 0.1), np.array([0.6, 0.0, 0.0, -0.6, 0.3, 0.3])
    timed = Plant(example_system, dt_int=1e-3)
    timed.reset(s0)
    step = apply_period(timed, u_new, u_old, StepTiming(0.0, 0.0, 0.004, False, 0.0), 0.02)
    by_hand = Plant(example_system, dt_int=1e-3)
    by_hand.reset(s0)
    first = by_hand.step(u_old, 0.004)
    rest = by_hand.step(u_new, 0.016)
    assert len(step.times) == 21 and step.times[-1] == pytest.approx(0.02)
    np.testing.assert_array_equal(step.samples[:5], first.samples)
    np.testing.assert_array_equal(step.state, rest.state)
    instant = Plant(example_system, dt_int=1e-3)
    instant.reset(s0)
    assert not np.allclose(instant.step(u_new, 0.02).state, step.state)  # the latency acts
    missed = Plant(example_system, dt_int=1e-3)
    missed.reset(s0)
    held = apply_period(missed, u_new, u_old, StepTiming(0.0, 0.0, 0.02, True, 0.0), 0.02)
    only_old = Plant(example_system, dt_int=1e-3)
    only_old.reset(s0)
    np.testing.assert_array_equal(held.state, only_old.step(u_old, 0.02).state)


def test_a_fixed_latency_is_what_the_plant_feels(loop):
    none = _swing(loop, {})
    fixed = _swing(loop, {"controller.latency": 0.006})
    s = fixed.summary
    assert s["latency_mode"] == "fixed" and s["deadline_misses"] == 0
    assert np.all(fixed["applied_latency_s"][:-1] == 0.006)
    assert np.all(none["applied_latency_s"][:-1] == 0.0)
    assert none.summary["latency_mode"] == "none"
    # both record what the device computed, measurement to command and the whole period
    assert np.all(fixed["latency_s"][:-1] > 0) and np.all(
        fixed["cycle_s"][:-1] >= fixed["latency_s"][:-1])
    n = min(len(none["x_toe"]), len(fixed["x_toe"]))
    gap = np.hypot(none["x_toe"][:n] - fixed["x_toe"][:n], none["z_toe"][:n] - fixed["z_toe"][:n])
    assert gap.max() > 1e-6  # 6 ms of the old input each period moves the toe


def test_a_late_command_is_a_deadline_miss_and_the_plant_gets_the_plan(loop, monkeypatch):
    ctl = loop.controller
    step = ctl.step
    held: dict[int, np.ndarray] = {}

    def slow(k, s):
        if k == 3:  # the device is 30 ms late with this command: past the 20 ms period
            held[k] = ctl.held_input()
            time.sleep(0.03)
        return step(k, s)

    monkeypatch.setattr(ctl, "step", slow)
    r = _swing(loop, {"controller.latency": "measured"})
    assert r["deadline_miss"][3] == 1.0 and r["applied_latency_s"][3] == pytest.approx(0.02)
    assert r.summary["deadline_misses"] >= 1
    assert r.summary["latency_s"]["max"] >= 0.03
    # the miss came from the plan before step 3's: its next input, not step 3's command
    assert held[3] is not None and not np.allclose(held[3], [r[f"u_{n}"][3] for n in
                                                             ("hm", "kf", "ke", "km", "pf",
                                                              "df")])


def test_the_first_plan_is_prepared_before_toe_off(loop):
    r = _swing(loop, {})
    s = r.summary
    # RTI's ten initial SQP iterations ran before step 0 (its preparation counted them when
    # they ran inside it): step 0 reuses the prepared plan like every later step
    assert s["start_time_s"] > 3 * r["preparation_time_s"][0] > 0.0


def test_the_plan_starts_where_the_leg_will_be_when_its_command_acts(loop):
    ctl = loop.controller
    s = loop.initial_state()
    s[6:9] = (1.5, -2.0, 0.5)  # joint rates [rad/s]: the leg moves during the latency
    u = np.array([0.4, 0.1, 0.0, -0.3, 0.2, 0.1])
    p = ctl.parameters(0)[0]
    x_dt = np.asarray(loop.controller.problem.model_integrator()(s, u, p)[0]).ravel()
    # over a whole interval the predictor is the OCP's own RK4
    np.testing.assert_allclose(ctl.ahead(0, s, u, ctl.dt), x_dt, rtol=1e-12, atol=1e-12)
    assert ctl.ahead(0, s, u, 0.0) is s
    half = ctl.ahead(0, s, u, 0.005)
    assert 0.0 < np.linalg.norm(half[:3] - s[:3]) < np.linalg.norm(x_dt[:3] - s[:3])
    # in the loop: a fixed latency's plan starts from the prediction, not the measurement
    plans: list[np.ndarray] = []
    loop.configure(override(PAPER, {"controller.latency": 0.005}))
    r = loop.run(progress=False, on_step=lambda k, st, d, toe: plans.append(d.solution.X[0]))
    believed = np.column_stack([r[f"q_{j}"] for j in ("hip", "knee", "ankle")])
    gaps = [np.linalg.norm(plans[k][:3] - believed[k]) for k in range(1, len(plans))]
    assert max(gaps) > 1e-4  # later plans start ahead of the measured q
    loop.configure(override(PAPER, {"controller.latency": 0.005,
                                    "controller.latency_compensation": False}))
    plans.clear()
    r = loop.run(progress=False, on_step=lambda k, st, d, toe: plans.append(d.solution.X[0]))
    believed = np.column_stack([r[f"q_{j}"] for j in ("hip", "knee", "ankle")])
    np.testing.assert_array_equal(np.array(plans)[:, :3], believed[:len(plans)])


def test_the_estimator_predicts_with_the_input_the_plant_got(loop, monkeypatch):
    """5 ms of a 20 ms period on the previous command: the open-loop estimate moves 5 ms with
    it and 15 ms with the new one; the bias observer (the OCP's interval) with their mean."""
    got: list[tuple[np.ndarray, float]] = []
    advance = loop.open_loop.advance
    monkeypatch.setattr(loop.open_loop, "advance",
                        lambda u, dt: (got.append((np.array(u), dt)), advance(u, dt))[1])
    seen: dict[int, np.ndarray] = {}  # what the observer predicts step k − 1 with, at step k
    loop.configure(override(PAPER, {"controller.latency": 0.005,
                                    "controller.observer_time_constant_s": 0.05}))
    r = loop.run(progress=False, on_step=lambda k, st, d, toe: seen.__setitem__(
        k, None if loop._last is None else loop._last[1].copy()))
    U = np.column_stack([r[f"u_{n}"] for n in ("hm", "kf", "ke", "km", "pf", "df")])[:-1]
    assert len(got) == 2 * len(U)  # step 0 too: the stance activations before its command
    for k in range(1, len(U)):
        (u1, h1), (u2, h2) = got[2 * k], got[2 * k + 1]
        np.testing.assert_array_equal(u1, U[k - 1])
        np.testing.assert_array_equal(u2, U[k])
        assert (h1, h2) == pytest.approx((0.005, 0.015))
    for k in range(2, len(U)):
        np.testing.assert_allclose(seen[k], 0.25 * U[k - 2] + 0.75 * U[k - 1], rtol=0,
                                   atol=1e-15)
    got.clear()
    r = _swing(loop, {})
    U = np.column_stack([r[f"u_{n}"] for n in ("hm", "kf", "ke", "km", "pf", "df")])[:-1]
    np.testing.assert_array_equal(np.array([u for u, _ in got]), U)  # no latency: the command
