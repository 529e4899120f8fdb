"""ω measured in closed loop, and the theorem check's arithmetic and verdicts."""

from __future__ import annotations

from dataclasses import replace

import pytest

from hneuro.io.scenario import load_scenario, override
from hneuro.sim.closedloop import ClosedLoop
from hneuro.sim.theorems import TheoremInputs, theorem_check

SCENARIO = override(load_scenario("paper"), {"controller.horizon": 10, "controller.solver": "rti",
                                 "controller.safety": "robust"})

BASE = TheoremInputs(omega_inf=0.005, alpha=10.0, gamma_obstacle=1500.0, gamma_fatigue=1500.0,
                     radius_m=0.04, mu0={"pf": 0.698, "df": 0.698},
                     T_f={"pf": 67.0, "df": 56.0}, T_r={"pf": 125.0, "df": 111.0},
                     min_h1_m2=1e-5, min_h={"pf": 0.002, "df": 0.002},
                     mu_min={"pf": 0.2, "df": 0.2}, robust_obstacle=True,
                     robust_fatigue=True, exact=True)


def test_theorem_bounds_are_the_papers():
    t = theorem_check(BASE)
    zeta1 = (100 + 50 + 3) / 2
    assert t["theorem1"]["zeta"] == zeta1
    assert t["theorem1"]["omega_bound_sq"] == pytest.approx(0.04**4 * 1500 / zeta1)
    inv_f, inv_r = 1 / 56.0, 1 / 111.0
    assert t["theorem2_df"]["omega_bound_sq"] == pytest.approx(
        4 * 1500 * 0.698 / (inv_f + inv_r + 2 * abs(inv_r - inv_f)))
    assert t["theorem1"]["phi"] == pytest.approx(zeta1 * 0.005**2 / 1500)
    assert all(v["hypothesis_held"] and v["conclusion_held"] and not v["finding"]
               for v in t.values())


def test_the_proofs_bounds_use_b_of_17():
    """The comparison lemma needs ‖ω̄‖² < bγ/ζ with b = −inf h: R² for the disc, μ₀ − μ_min for
    fatigue; the paper prints b²γ₁/ζ₁ and γμ₀/ζ."""
    t = theorem_check(BASE)
    zeta1 = (100 + 50 + 3) / 2
    assert t["theorem1"]["omega_bound_sq_proof"] == pytest.approx(0.04**2 * 1500 / zeta1)
    inv_f, inv_r = 1 / 56.0, 1 / 111.0
    assert t["theorem2_df"]["omega_bound_sq_proof"] == pytest.approx(
        4 * 1500 * (0.698 - 0.2) / (inv_f + inv_r + 2 * abs(inv_r - inv_f)))
    # an ω between the two Theorem 1 bounds: the proof's hypothesis holds, the paper's does not
    w = (0.5 * (t["theorem1"]["omega_bound_sq"] + t["theorem1"]["omega_bound_sq_proof"])) ** 0.5
    between = theorem_check(replace(BASE, omega_inf=w, min_h1_m2=-1.0))["theorem1"]
    assert not between["bound_held"] and between["bound_held_proof"]
    assert between["finding_proof"] and not between["finding"]


def test_a_collision_under_the_hypothesis_is_a_finding():
    t = theorem_check(replace(BASE, min_h1_m2=-1e-5))  # toe inside the disc, beyond φ
    assert t["theorem1"]["hypothesis_held"] and not t["theorem1"]["conclusion_held"]
    assert t["theorem1"]["finding"]
    # the same collision with an active slack is not a finding: the hypothesis failed
    t = theorem_check(replace(BASE, min_h1_m2=-1e-5, exact=False))
    assert not t["theorem1"]["hypothesis_held"] and not t["theorem1"]["finding"]
    # nor with ω above the bound
    t = theorem_check(replace(BASE, min_h1_m2=-1e-5, omega_inf=0.01))
    assert not t["theorem1"]["bound_held"] and not t["theorem1"]["finding"]
    # φ forgives a dip smaller than itself
    phi = theorem_check(BASE)["theorem1"]["phi"]
    assert theorem_check(replace(BASE, min_h1_m2=-0.5 * phi))["theorem1"]["conclusion_held"]


def test_a_fatigue_dip_with_mu_estimated_is_not_a_finding():
    """(34) on the estimate μ̂ is not (34) on μ: Theorem 2's hypothesis needs μ measured."""
    dip = replace(BASE, min_h={"pf": 0.002, "df": -1e-4})
    assert theorem_check(dip)["theorem2_df"]["finding"]
    t = theorem_check(replace(dip, fatigue_measured=False))["theorem2_df"]
    assert not t["enforced"] and not t["hypothesis_held"] and not t["finding"]
    assert not t["conclusion_held"]  # still reported: the dip is real
    assert theorem_check(replace(dip, fatigue_measured=False))["theorem1"]["hypothesis_held"]


@pytest.fixture(scope="module")
def loop(example_subject):
    # the paper's form: the only one whose rows are the theorems' conditions (24), (34)
    return ClosedLoop(example_subject, SCENARIO)


def _swing(loop, **settings):
    """One swing of SCENARIO with ``settings`` (dotted keys, ``.`` written ``__``)."""
    loop.configure(override(SCENARIO, {k.replace("__", "."): v for k, v in settings.items()}))
    return loop.run(progress=False).summary


def test_measured_omega_grows_with_the_disturbance(loop):
    quiet = _swing(loop, disturbance__enabled=False)
    one = _swing(loop)
    two = _swing(loop, disturbance__scale=2.0)
    # without disturbance only the model's coarser integration (RK4 at 5 ms against the 1 ms
    # plant) remains: an order of magnitude below the disturbed ω (measured 5.4 %, 3.3e-4 against
    # 6.2e-3, with the terminal cost V; 4-5 % with the former V/2)
    assert quiet["omega_inf"] < 0.1 * one["omega_inf"]
    # ω is linear in a small disturbance
    assert two["omega_inf"] / one["omega_inf"] == pytest.approx(2.0, rel=0.1)
    assert one["omega_parts_inf"]["delta"] > one["omega_parts_inf"]["epsilon"]
    assert one["theorems"]["theorem1"]["omega_inf_sq"] == pytest.approx(one["omega_inf"] ** 2)
    assert one["theorems"]["theorem1"]["enforced"]  # robust, exact
    nominal = _swing(loop, controller__safety="nominal")
    assert not nominal["theorems"]["theorem1"]["enforced"]
