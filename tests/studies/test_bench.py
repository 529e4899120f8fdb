"""The bench's do-mpc peer solves our NLP: its first step agrees with our Ipopt's. do-mpc is in
the ``bench`` extra (``make bench``), not in CI's ``test`` one: there this skips. No timing."""

from __future__ import annotations

import pytest

from hneuro.io.scenario import load_scenario, override
from hneuro.sim.closedloop import ClosedLoop


def test_do_mpc_first_step_agrees_with_ipopt(example_subject):
    pytest.importorskip("do_mpc")
    from hneuro.studies.bench import first_step_ipopt, peer_do_mpc

    sc = override(load_scenario("paper"), {"controller.horizon": 5, "controller.solver": "ipopt"})
    loop = ClosedLoop(example_subject, sc)
    res = peer_do_mpc(loop, 1, first_step_ipopt(loop))
    assert res is not None
    check = res["first_step_vs_ipopt"]
    assert check["peer_status"] == "Solve_Succeeded"
    assert check["agrees"], check  # |Δu₀| <= 5e-3 and the toe path within 0.05 mm
