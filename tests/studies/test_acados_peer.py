"""The acados bench peer: a missing install is reported, not crashed; where acados is installed
(``make bench`` puts it in .venv/acados; CI installs only the ``test`` extra, so there these
skip), its first-step solution is the same as ours. No timing assertions."""

from __future__ import annotations

import multiprocessing
from dataclasses import replace
from pathlib import Path

import casadi as cs
import numpy as np
import pytest

from hneuro.io.scenario import Scenario
from hneuro.model.layout import Q
from hneuro.sim.closedloop import ClosedLoop
from hneuro.studies import acados_peer


@pytest.fixture
def fresh_shim(monkeypatch):
    """The shim as if nothing were loaded yet in this process."""
    monkeypatch.setattr(acados_peer, "_loaded", None)
    return acados_peer


def test_missing_install_is_reported_in_one_line(fresh_shim, monkeypatch, tmp_path):
    monkeypatch.setenv(acados_peer.TARGET_ENV, str(tmp_path / "nowhere"))
    module, reason = fresh_shim.acados_status()
    assert module is None
    assert reason.startswith("not installed")
    msg = fresh_shim.skip_message(reason)
    assert "\n" not in msg
    assert msg.startswith("acados peer skipped: not installed")
    assert "make bench" in msg
    with pytest.raises(acados_peer.AcadosUnavailable):
        fresh_shim.AcadosRtiSolver(None)  # the guard comes before anything is built


def test_incomplete_install_is_reported(fresh_shim, monkeypatch, tmp_path):
    template = tmp_path / "acados" / "acados_template"
    template.mkdir(parents=True)
    (template / "__init__.py").write_text("")
    monkeypatch.setenv(acados_peer.TARGET_ENV, str(tmp_path))
    module, reason = fresh_shim.acados_status()
    assert module is None and reason.startswith("incomplete install")


def test_shim_variables_point_into_the_target(tmp_path):
    env = acados_peer.acados_env(tmp_path)
    assert env["ACADOS_SOURCE_DIR"] == str(tmp_path / "acados" / "install")
    assert env["ACADOS_PYTHON_INTERFACE_PATH"] == str(tmp_path / "acados" / "acados_template")
    assert env["TERA_PATH"].endswith("install/bin/t_renderer")
    assert env["LD_LIBRARY_PATH"].split(":")[0] == str(tmp_path / "acados" / "install" / "lib")


def test_the_peers_qp_runs_to_the_controllers_rti_qp_targets():
    """A fair peer: acados's HPIPM gets by default the KKT tolerance (all four residuals) and
    the iteration cap of the HPIPM QP the controller's RTI builds (checked without acados: on
    the QP solver options of a toy OCP's RTI made as the controller makes it)."""
    import inspect

    from hneuro.control.controller import make_solver
    from hneuro.solvers.qp_hpipm import HPIPM_MAX_ITER, HPIPM_TOL
    from hneuro.solvers.toys import van_der_pol

    settings = Scenario().controller
    assert settings.solver == "rti" and settings.rti_qp == "hpipm"
    ours = make_solver("rti", van_der_pol(x2_min=-0.6), settings, compiled=False)
    hpipm = ours.qp._opts["hpipm"]
    peer = inspect.signature(acados_peer.AcadosRtiSolver.__init__).parameters
    tol = {hpipm[k] for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")}
    assert tol == {peer["qp_tol"].default} == {HPIPM_TOL}
    assert peer["qp_iter_max"].default == hpipm["iter_max"] == HPIPM_MAX_ITER
    assert peer["hpipm_mode"].default == acados_peer.HPIPM_MODE  # acados's own (see there)


def _require_acados():
    reason = acados_peer.why_unavailable()  # loads nothing (see below)
    if reason:
        pytest.skip(acados_peer.skip_message(reason))


def test_checking_the_install_loads_nothing():
    """The bench's parent process and this suite run our RTI (casadi's HPIPM): acados's
    libraries, with the same sonames, must be loaded only in processes of their own."""
    _require_acados()
    maps = Path("/proc/self/maps").read_text()
    assert "acados/install/lib" not in maps


def _first_step_agreement() -> None:
    """N = 5: acados's converged first step is our Gauss-Newton SQP's fixed point (to ~1e-11
    measured) and within the bench's cross-check tolerance of our Ipopt's."""
    from hneuro.io.bundled import subject_path
    from hneuro.io.subject import load_subject
    from hneuro.solvers.rti import RtiSolver
    from hneuro.studies.bench import CROSS_CHECK_TOE_MM, CROSS_CHECK_U0_TOL, first_step_ipopt

    base = Scenario()
    sc = replace(base, controller=replace(base.controller, horizon=5))
    loop = ClosedLoop(load_subject(subject_path("example")), sc)  # Ipopt, the default
    ctl = loop.controller
    desc = ctl.solver.desc
    ref = first_step_ipopt(loop)
    x0, P, guess = ref["x0"], ctl.parameters(0), ctl.reference_guess(0, ref["x0"])
    cs_file = cs.__file__
    peer = acados_peer.AcadosRtiSolver(desc, condensing="full")
    X, U, info = peer.converged_solution(x0, P, guess)
    assert info["converged"], info
    assert cs.__file__ == cs_file and cs.has_nlpsol("ipopt")  # the wheel's casadi stayed out

    assert np.max(np.abs(U[0] - ref["u0"])) <= CROSS_CHECK_U0_TOL
    fk = loop.system.leg.casadi()["fk"]
    toe = np.array([np.asarray(fk(x[Q])).ravel() for x in X])
    assert 1e3 * np.max(np.linalg.norm(toe - ref["toe"], axis=1)) <= CROSS_CHECK_TOE_MM

    # ProxQP reaches 1e-12; HPIPM (RTI's default) stops near 1e-9, too loose for a fixed point
    sqp = RtiSolver(desc, backend="condensed", qp_eps_abs=1e-12, qp_max_iter=100000)
    ours = sqp.initialize(x0, P, guess=guess, sqp_iters=60)
    assert ours is not None
    np.testing.assert_allclose(U, ours.U, atol=1e-7)
    np.testing.assert_allclose(X, ours.X, atol=1e-7)


def test_first_step_agrees_with_ipopt():
    """:func:`_first_step_agreement` in a process of its own, where acados may load (its
    traceback, if any, is printed above)."""
    _require_acados()
    proc = multiprocessing.get_context("spawn").Process(target=_first_step_agreement)
    proc.start()
    proc.join(900)
    assert proc.exitcode == 0
