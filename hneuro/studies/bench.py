"""``hneuro bench``: per-step cost of Ipopt and RTI on the paper scenario, the device's loop, peers.

One process, one machine: for each horizon N the disturbed paper swing (``scenarios/paper.toml``,
the idealized loop) is run with Ipopt and with RTI; the tables give the median, p99 and largest
per-step time (bench.json also keeps the p95), the real-time factor (median per-step time /
control step), the closed-loop outcome, and the largest toe-path gap between the two. The
device row runs the default scenario — the device's loop: late noisy sensing, the EKF, margins,
RTI on HPIPM — and times what the device computes per period (``cycle_s``: the estimator, the
solver's feedback and preparation, the margins) and between a measurement and its command
(``latency_s``).

The peer is do-mpc (optional ``bench`` extra) solving the very same OCP — same casadi dynamics
(the RK4 interval map), stage and terminal costs and sub-step barrier rows with linear
soft-constraint penalties — on the same plant for the first steps of the swing. The second peer
is acados (:mod:`hneuro.studies.acados_peer`; ``make bench`` installs it into ``.venv/acados``):
SQP-RTI with HPIPM on the same OCP, full and partial condensing, the whole disturbed swing at
every N like ours, preparation and feedback timed apart, its QPs at our RTI's tolerance and
iteration cap, timed both through its Python wrapper and by its own ``time_tot``. On the first
step of each N the peers' solutions are cross-checked against our Ipopt's (u₀ and the predicted
toe path). Speed is measured here, never in the test suite.
"""

from __future__ import annotations

import json
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import casadi as cs
import numpy as np

from hneuro.io.atomic import write_text_atomic
from hneuro.io.bundled import subject_path
from hneuro.io.scenario import NO_DISTURBANCE, Scenario, load_scenario, override
from hneuro.io.subject import load_subject
from hneuro.model.layout import Q
from hneuro.model.plant import Plant
from hneuro.sim.closedloop import ClosedLoop
from hneuro.sim.recorder import RunResult
from hneuro.solvers.codegen import waiting
from hneuro.solvers.transcription import build_row_map

HORIZONS = (10, 20, 40, 80)
#: The first-step cross-check's tolerances against our Ipopt: largest |Δu₀| (inputs are
#: activations in [0, 1]) and largest gap of the predicted toe path. Ipopt stops at its
#: acceptable tolerance (controller.IPOPT_OPTIONS), so it is the loosest of the solvers: at
#: N = 5..40 acados and our own Gauss-Newton SQP agreed with each other to ~1e-11 and with Ipopt
#: to ~2e-3 in u₀ and ~1e-3 mm in the toe path.
CROSS_CHECK_U0_TOL = 5e-3
CROSS_CHECK_TOE_MM = 0.05
ACADOS_CONDENSING = ("full", "partial")
#: acados's full condensing is run up to this N: HPIPM's dense QP returned NaN from N = 40 on
#: (18 failures in the swing), at ~0.5 s per step.
ACADOS_FULL_MAX_N = 40
#: Our runs per N: (label, solver, RTI QP backend). "rti" is the default backend (HPIPM);
#: "rti-condensed" the dense condensed QP it replaced, for the before/after.
RUNS = (("ipopt", "ipopt", None), ("rti", "rti", "hpipm"), ("rti-condensed", "rti", "condensed"))


#: The per-step statistics of bench.json's records, in ms: key -> percentile.
STATS = (("median_ms", 50), ("p95_ms", 95), ("p99_ms", 99), ("max_ms", 100))


def _stats_ms(x) -> dict[str, float]:
    """Median, p95, p99 and largest of per-step times ``x`` [s], in ms (numpy's linear
    interpolation between order statistics: a swing of ~35 steps has its p99 between its two
    slowest); NaN for no steps."""
    x = 1e3 * np.asarray(x, float)
    if x.size == 0:
        return {key: float("nan") for key, _ in STATS}
    return {key: float(np.percentile(x, q)) for key, q in STATS}


def _toe(result) -> np.ndarray:
    return np.column_stack([result["x_toe"], result["z_toe"]])


def _path_gap(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    return float(np.max(np.linalg.norm(a[:n] - b[:n], axis=1)))


def _toe_nodes(loop: ClosedLoop, X) -> np.ndarray:
    """The predicted toe path (N+1, 2) of a plan's states X (N+1, nx)."""
    fk = loop.system.leg.casadi()["fk"]
    return np.array([np.asarray(fk(np.asarray(x)[Q])).ravel() for x in X])


def first_step_ipopt(loop: ClosedLoop, max_iter: int = 3000) -> dict:
    """Our Ipopt's solution of the first step's OCP (x0 = the swing's initial state, the
    reference as guess): what the peers are cross-checked against. The controller's Ipopt
    stops at ``controller.start_max_iter`` or its CPU limit, so this one is the
    same solver with ``max_iter`` iterations and no time limit. Also our Gauss-Newton SQP's
    fixed point (RTI's SQP iterations with QPs to 1e-10), the point acados's SQP must reach
    if the problem is the same."""
    from hneuro.control.controller import make_solver
    from hneuro.solvers.rti import RtiSolver

    ctl = loop.controller
    desc = ctl.solver.desc
    settings = replace(ctl.settings, max_iter=max_iter, max_cpu_time_s=1e6,
                       start_max_iter=max_iter, start_max_cpu_time_s=1e6)
    ipopt = make_solver("ipopt", desc, settings)
    x0 = loop.initial_state()
    P, guess = ctl.parameters(0), ctl.reference_guess(0, x0)
    sol = ipopt.solve(x0, P, guess)
    # ProxQP (condensed) solves QPs to 1e-10; HPIPM, RTI's default, stops near 1e-9
    sqp = RtiSolver(desc, backend="condensed", qp_eps_abs=1e-10, qp_max_iter=100000).initialize(
        x0, P, guess=guess, sqp_iters=60)
    return {"x0": x0, "u0": np.asarray(sol.U[0]), "X": np.asarray(sol.X),
            "toe": _toe_nodes(loop, sol.X), "status": sol.stats.status,
            "success": sol.stats.success,
            "sqp_u0": None if sqp is None else np.asarray(sqp.U[0]),
            "sqp_X": None if sqp is None else np.asarray(sqp.X)}


def _cross_check(loop: ClosedLoop, ref: dict, u0, X) -> dict:
    du = float(np.max(np.abs(np.asarray(u0)[:len(ref["u0"])] - ref["u0"])))
    gap = 1e3 * _path_gap(_toe_nodes(loop, X), ref["toe"])
    out = {"u0_max_abs_diff": du, "toe_path_gap_mm": gap,
           "agrees": bool(du <= CROSS_CHECK_U0_TOL and gap <= CROSS_CHECK_TOE_MM),
           "tolerance": {"u0": CROSS_CHECK_U0_TOL, "toe_path_mm": CROSS_CHECK_TOE_MM},
           "ipopt_status": ref["status"]}
    if ref.get("sqp_u0") is not None:
        n = len(ref["sqp_u0"])
        out["u0_max_abs_diff_to_our_sqp"] = float(np.max(np.abs(np.asarray(u0)[:n]
                                                                - ref["sqp_u0"])))
        out["toe_path_gap_to_our_sqp_mm"] = 1e3 * _path_gap(_toe_nodes(loop, X),
                                                             _toe_nodes(loop, ref["sqp_X"]))
    return out


def _do_mpc_model(do_mpc, desc, F: cs.Function):
    """do-mpc's discrete model of our OCP: x⁺ = F(x, u) (our RK4 interval), the stage and
    terminal costs ½‖r‖² and the solver rows, with the L1 slacks σ ≥ 0 (one per soft row)
    as extra inputs at the linear cost w·σ. Returns (model, ub) with the rows' expression
    "rows" ≤ ub."""
    rows = build_row_map(desc)
    ns = desc.n_soft
    model = do_mpc.model.Model("discrete", "SX")
    x = model.set_variable("_x", "x", (desc.nx, 1))
    # Our L1 slacks are one per soft row and interval, shared by its sub-steps; do-mpc's soft
    # constraints have one slack per row and sub-step (a sum of violations, not their maximum:
    # another NLP once a slack is active, as the robust rows' often are). So, as in the acados
    # peer, the slacks are extra inputs σ >= 0 with the linear cost w·σ and the rows are hard.
    u = model.set_variable("_u", "u", (desc.nu + ns, 1))
    p = model.set_variable("_tvp", "p", (desc.np_, 1))
    ua, sigma = u[:desc.nu], u[desc.nu:]
    x_end, X_sub = F(x, ua, p)
    model.set_rhs("x", x_end)
    r = desc.stage_residual(x, ua, p, x_end)
    model.set_expression("lterm", 0.5 * cs.sumsqr(r) + cs.dot(desc.slack_weights, sigma))
    model.set_expression("mterm", 0.5 * cs.sumsqr(desc.terminal_residual(x, p)))
    prev = [x] + [X_sub[:, j] for j in range(desc.n_sub - 1)]
    c = cs.vertcat(*[desc.path_at(X_sub[:, j], ua, p, (j + 1) / desc.n_sub, prev[j])
                     for j in range(desc.n_sub)])
    # the solver rows: lo <= c[src] + sign σ[slack] <= hi, as -(...) <= -lo for finite lo and
    # (...) <= hi for finite hi
    M = rows.slack_incidence(ns)
    g = c[rows.src.tolist()] + cs.mtimes(M, sigma)
    lo_rows, hi_rows = np.isfinite(rows.lo), np.isfinite(rows.hi)
    cons = cs.vertcat(-g[np.flatnonzero(lo_rows).tolist()], g[np.flatnonzero(hi_rows).tolist()])
    ub = np.concatenate([-rows.lo[lo_rows], rows.hi[hi_rows]])
    model.set_expression("rows", cons)
    model.setup()
    return model, ub


def _do_mpc_controller(do_mpc, model, ub: np.ndarray, ctl):
    """do-mpc's MPC on ``model`` with our horizon, step [s], input bounds (σ ≥ 0) and
    parameters: step k's interval j takes row k + j of the controller ``ctl``'s ``P_all``
    (one row per control step, read when do-mpc asks), the terminal cost the last
    interval's. Its Ipopt stops at 1e-6."""
    desc = ctl.solver.desc
    ns = desc.n_soft
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = desc.N
    mpc.settings.t_step = desc.dt
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                "ipopt.max_iter": 100, "ipopt.tol": 1e-6}
    mpc.set_objective(lterm=model.aux["lterm"], mterm=model.aux["mterm"])
    mpc.set_rterm(u=np.zeros(desc.nu + ns))
    mpc.bounds["lower", "_u", "u"] = np.concatenate([desc.u_lb, np.zeros(ns)])
    mpc.bounds["upper", "_u", "u"] = np.concatenate([desc.u_ub, np.full(ns, np.inf)])
    mpc.set_nl_cons("rows", model.aux["rows"], ub=ub)
    tvp = mpc.get_tvp_template()

    def tvp_fun(t_now):
        k = int(np.round(float(np.ravel(t_now)[0]) / desc.dt))
        for j in range(desc.N + 1):  # the terminal cost takes the last interval's parameters
            tvp["_tvp", j, "p"] = ctl.P_all[min(k + min(j, desc.N - 1), len(ctl.P_all) - 1)]
        return tvp

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    return mpc


def _run_do_mpc(loop: ClosedLoop, mpc, n_steps: int, ref: dict | None
                ) -> tuple[list[float], dict | None]:
    """``n_steps`` of do-mpc's MPC on a fresh undisturbed plant from the swing's initial
    state: the per-step times [s] and, with ``ref``, the first step's cross-check."""
    desc = loop.controller.solver.desc
    plant = Plant(loop.system, NO_DISTURBANCE, dt_int=loop.scenario.plant_dt_s)
    plant.reset(loop.initial_state())
    mpc.x0 = plant.state
    mpc.set_initial_guess()
    times = []
    check = None
    for i in range(n_steps):
        t0 = time.perf_counter()
        u0 = np.asarray(mpc.make_step(plant.state.copy())).ravel()
        times.append(time.perf_counter() - t0)
        if i == 0 and ref is not None:  # the first step's plan against our Ipopt's
            X = np.array([np.asarray(mpc.opt_x_num["_x", j, 0, -1]).ravel()
                          for j in range(desc.N + 1)])
            check = _cross_check(loop, ref, u0, X)
            check["peer_status"] = str(mpc.solver_stats.get("return_status", "?"))
            check["peer_iterations"] = int(mpc.solver_stats.get("iter_count", -1))
        plant.step(np.clip(u0[:loop.system.u_min.size], loop.system.u_min, loop.system.u_max),
                   desc.dt)
    return times, check


def peer_do_mpc(loop: ClosedLoop, n_steps: int, ref: dict | None = None) -> dict | None:
    """The same OCP in do-mpc, closed loop on the same (undisturbed) plant for ``n_steps``;
    None if do-mpc is not installed. ``ref`` (:func:`first_step_ipopt`): cross-check the
    first step against it."""
    try:
        with warnings.catch_warnings():  # do-mpc announces every optional feature it lacks
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError:
        return None
    ctl = loop.controller
    desc = ctl.solver.desc
    if desc.path_constraint is None:  # the controller's OCP always has its barrier rows
        raise ValueError("peer_do_mpc needs an OCP with path constraints")
    # ctl.solver.integrator: the very discretization our solvers plan with
    model, ub = _do_mpc_model(do_mpc, desc, ctl.solver.integrator)
    mpc = _do_mpc_controller(do_mpc, model, ub, ctl)
    times, check = _run_do_mpc(loop, mpc, n_steps, ref)
    out = {"per_step": _stats_ms(times), "n_steps": n_steps,
           "do_mpc_version": getattr(do_mpc, "__version__", "?")}
    if check is not None:
        out["first_step_vs_ipopt"] = check
    return out


def peer_acados(loop: ClosedLoop, condensing: str, ref: dict, log=print) -> dict:
    """acados SQP-RTI (HPIPM, ``condensing`` "full" or "partial") in our closed loop: the
    controller's solver is swapped for it for one warm-up and one measured swing, then put
    back. Returns the row's fields and the first-step cross-check against ``ref``."""
    from hneuro.studies.acados_peer import AcadosRtiSolver

    ctl = loop.controller
    desc = ctl.solver.desc
    t0 = time.perf_counter()
    peer = AcadosRtiSolver(desc, condensing=condensing)
    build_s = time.perf_counter() - t0
    for qp_tol in (1e-10, 1e-8):  # HPIPM returned NaN (status 3) at 1e-10 for N >= 20
        X, U, info = peer.converged_solution(ref["x0"], ctl.parameters(0),
                                             ctl.reference_guess(0, ref["x0"]), qp_tol=qp_tol,
                                             tol=1e-9 if qp_tol < 1e-9 else 1e-7)
        info["qp_tol"] = qp_tol
        if info["converged"]:
            break
    check = _cross_check(loop, ref, U[0], X)
    check.update(info)
    ours = ctl.solver
    key = next(k for k, (_, s) in ctl._built.items() if s is ours)
    ctl._built[key] = (ctl.problem, peer)  # run() looks the solver up here
    ctl.solver = peer
    try:
        loop.run(progress=False)  # warm-up
        peer.solve_log.clear()
        r = loop.run(progress=False)
    finally:
        ctl._built[key] = (ctl.problem, ours)
        ctl.solver = ours
    s = r.summary
    step_t = np.asarray(r["solve_time_s"][:-1])
    return {"result": r, "row": {
        "solver": "acados", "condensing": condensing, "qp_solver": peer.qp_solver,
        "cond_N": peer.cond_N, "N": desc.N, "per_step": _stats_ms(step_t),
        "real_time_factor": float(np.median(step_t) / desc.dt),
        "collided": s["collided"], "min_clearance_mm": 1e3 * s["min_clearance_m"],
        "reached_target": s["reached_target"], "solver_failures": s["solver_failures"],
        "iterations_median": s["iterations"]["median"],
        "feedback": _stats_ms(r["feedback_time_s"][:-1]),
        "preparation": _stats_ms(r["preparation_time_s"][:-1]),
        **acados_own_times(peer.solve_log, len(step_t), peer.qp_iter_max),
        **({"start_ms": 1e3 * float(s["start_time_s"]),
            "own_start_time_tot_ms": 1e3 * peer.start_time_tot_s} if "start_time_s" in s else {}),
        "qp_tol": peer.qp_tol, "qp_iter_max": peer.qp_iter_max, "hpipm_mode": peer.hpipm_mode,
        "first_step_vs_ipopt": check, "build_s": build_s}}


def acados_own_times(log: list[dict], n_steps: int, qp_iter_max: int) -> dict[str, Any]:
    """An acados row's fields from its solver's per-solve log (one entry per control step):
    acados's own ``time_tot`` per step, of the preparation and of the feedback ([ms]
    statistics), and how many feedback QPs ran to the iteration cap. ``n_steps``: the steps
    the swing solved (ValueError if the log has another count: the times would not be the
    swing's)."""
    if len(log) != n_steps:
        raise ValueError(f"acados logged {len(log)} solves for {n_steps} control steps")
    return {"own_time_tot": {
        "per_step": _stats_ms([e["time_tot_s"] for e in log]),
        "preparation": _stats_ms([e["time_tot_preparation_s"] for e in log]),
        "feedback": _stats_ms([e["time_tot_feedback_s"] for e in log])},
        "qp_iter_cap_reached": int(sum(e["qp_iter"] >= qp_iter_max for e in log))}


#: The scenario of the bench's paper rows (Ipopt, RTI, the peers): the paper's idealized loop.
BENCH_SCENARIO = "paper"


def _bench_scenario(N: int, solver: str = "ipopt", qp: str | None = None) -> Scenario:
    """The paper's scenario at horizon N with ``solver`` (RTI on the QP solver ``qp``)."""
    return override(load_scenario(BENCH_SCENARIO),
                    {"controller.horizon": N, "controller.solver": solver,
                     **({"controller.rti_qp": qp} if qp else {})})


def device_scenario(N: int) -> Scenario:
    """The device row's scenario: the default (the device's loop) at horizon N, nothing else
    changed — its solver, QP solver, safety form, sensing, estimator and margins are the
    defaults'."""
    return override(Scenario(), {"controller.horizon": N})


def acados_rows(N: int, ref: dict) -> dict[str, dict]:
    """The acados rows at horizon N ({condensing: row}, each with its swing's toe path under
    "toe"), cross-checked against ``ref`` (:func:`first_step_ipopt`), from a fresh loop on the
    bench's subject and scenario. Runs in a process of its own
    (:func:`acados_rows_in_own_process`)."""
    loop = ClosedLoop(load_subject(subject_path("example")), _bench_scenario(N))
    out = {}
    for cond in ACADOS_CONDENSING:
        if cond == "full" and N > ACADOS_FULL_MAX_N:
            continue
        res = peer_acados(loop, cond, ref)
        out[cond] = res["row"] | {"toe": _toe(res["result"]).tolist()}
    return out


def acados_rows_in_own_process(N: int, ref: dict) -> dict[str, dict]:
    """:func:`acados_rows` in a child process. acados's HPIPM and BLASFEO and casadi's (our RTI's
    QP solver) are different builds with the same sonames, so one process can hold only one of
    them: with both loaded, the second user's solves crashed (a segmentation fault). The
    parent's ``ref`` goes along, so Ipopt's reference solve is not repeated."""
    with tempfile.TemporaryDirectory() as tmp:
        ref_file, out = Path(tmp) / "ref.pickle", Path(tmp) / "acados_rows.json"
        ref_file.write_bytes(pickle.dumps(ref))
        subprocess.run([sys.executable, "-m", "hneuro.studies.bench", "--acados-rows", str(N),
                        str(ref_file), str(out)], check=True)
        rows: dict[str, dict] = json.loads(out.read_text())
    return rows


def moment() -> dict[str, Any]:
    """When, and how busy the machine was: UTC time (ISO 8601, seconds) and the 1-, 5- and
    15-minute load averages (runnable processes, ``os.getloadavg``). Per-step times on a
    2-core machine double when another process holds a core, so a reader needs the load at
    both ends of the run to judge them."""
    return {"time_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "loadavg": [round(x, 2) for x in os.getloadavg()]}


def _cpu_model() -> str:
    try:  # Linux; elsewhere platform.processor() is the best there is
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def _git_commit() -> dict[str, Any] | None:
    """The hneuro checkout's HEAD and whether tracked files differ from it (None: no git, or
    not a checkout). A dirty tree means the numbers are of code no commit holds."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head, "dirty": bool(dirty)}


def machine_info() -> dict[str, Any]:
    """What the numbers ran on: CPU model and count, OS, Python and the versions of the
    libraries the solvers are (casadi: Ipopt, HPIPM, ProxQP; pinocchio: the dynamics)."""
    from importlib.metadata import PackageNotFoundError, version

    def ver(dist: str) -> str | None:
        try:
            return version(dist)
        except PackageNotFoundError:
            return None

    return {"cpu_model": _cpu_model(), "cpu_count": os.cpu_count(),
            "platform": platform.platform(), "python": platform.python_version(),
            "versions": {"casadi": cs.__version__, "pinocchio": ver("pin"),
                         "numpy": np.__version__, "hneuro": ver("hneuro")},
            "git": _git_commit()}


@dataclass
class OurRun:
    """One of our rows at one horizon: the closed loop (the peers' first-step reference is
    solved on it), its measured swing and its row of ``bench.json``."""

    loop: ClosedLoop
    result: RunResult
    row: dict[str, Any]


def _bench_header(horizons, peer: bool, peer_steps: int) -> dict[str, Any]:
    """``bench.json``'s first fields: the machine with the load at the start, the settings."""
    base = load_scenario(BENCH_SCENARIO).controller
    return {
        "machine": machine_info() | {"start": moment()},
        "settings": {"subject": "example", "scenario": BENCH_SCENARIO, "safety": base.safety,
                     "dt_s": base.dt_s, "horizons": [int(n) for n in horizons], "peer": peer,
                     "peer_steps": peer_steps, "device": device_settings(device_scenario(20))}}


def device_settings(sc: Scenario) -> dict[str, Any]:
    """What the device row's loop is (bench.json ``settings.device``; not its horizon)."""
    c, sen = sc.controller, sc.sensing
    return {"scenario": "default", "solver": c.solver, "qp": c.rti_qp, "safety": c.safety,
            "estimator": sc.estimator.kind, "margin_kappa": c.margin_kappa,
            "sensing": {"q_noise_rad": sen.q_noise_rad, "dq_noise_rad_s": sen.dq_noise_rad_s,
                        "delay_s": sen.delay_s},
            "disturbed": sc.disturbance.enabled}


def _acados_available(results: dict, log) -> bool:
    """Whether the acados peer can run; if not, why goes into ``results`` and the log."""
    from hneuro.studies.acados_peer import skip_message, why_unavailable

    why_not = why_unavailable()  # acados loads in its own process only
    if why_not:
        results["peer_acados"] = {"skipped": why_not}
        log(skip_message(why_not))
    return not why_not


def _swing_row(solver: str, N: int, dt_s: float, r: RunResult) -> dict[str, Any]:
    """A row of ``bench.json`` from a measured swing: per-step times [ms] (the last entry,
    the final state's, has no solve), real-time factor (median per-step time ÷ the control
    step ``dt_s`` [s]) and the swing's outcome."""
    s = r.summary
    step_t = np.asarray(r["solve_time_s"][:-1])
    return {"solver": solver, "N": N, "per_step": _stats_ms(step_t),
            "real_time_factor": float(np.median(step_t) / dt_s),
            "collided": s["collided"], "min_clearance_mm": 1e3 * s["min_clearance_m"],
            "reached_target": s["reached_target"], "solver_failures": s["solver_failures"],
            "iterations_median": s["iterations"]["median"],
            "feedback": _stats_ms(r["feedback_time_s"][:-1]),
            "preparation": _stats_ms(r["preparation_time_s"][:-1]),
            # the first plan, before toe-off, where the run prepares it there (not a step)
            **({"start_ms": 1e3 * float(s["start_time_s"])} if "start_time_s" in s else {})}


def device_row(N: int, dt_s: float, r: RunResult) -> dict[str, Any]:
    """The device row of ``bench.json`` from a measured swing of :func:`device_scenario`: per
    step [ms] the device's whole work of the period (``cycle``, also ``per_step``), the latency
    from a measurement to its command (``latency``), the solver's part (``solve``, with its
    preparation and feedback), how many steps' cycle ran past the control step ``dt_s`` [s] and
    past half of it, the first step apart, the first plan's time before toe-off where the run
    reports it (``start_time_s``) and the swing's outcome. The last entry of a swing's columns
    (the final state's) has no step."""
    try:
        cycle = np.asarray(r["cycle_s"][:-1], float)
        latency = np.asarray(r["latency_s"][:-1], float)
    except KeyError as exc:
        raise RuntimeError(f"the device row needs the run's {exc} column (the device's timing "
                           "per step), which this hneuro's runs do not record") from exc
    step_t = np.asarray(r["solve_time_s"][:-1], float)
    s = r.summary
    return {"N": N, "steps": int(cycle.size), "per_step": _stats_ms(cycle),
            "cycle": _stats_ms(cycle), "latency": _stats_ms(latency), "solve": _stats_ms(step_t),
            "preparation": _stats_ms(r["preparation_time_s"][:-1]),
            "feedback": _stats_ms(r["feedback_time_s"][:-1]),
            "cycle_over_period": int(np.sum(cycle > dt_s)),
            "cycle_over_half_period": int(np.sum(cycle > 0.5 * dt_s)),
            "first_step": {"cycle_ms": 1e3 * float(cycle[0]) if cycle.size else float("nan"),
                           "latency_ms": 1e3 * float(latency[0]) if latency.size
                           else float("nan")},
            "real_time_factor": float(np.median(cycle) / dt_s) if cycle.size else float("nan"),
            **({"start_ms": 1e3 * float(s["start_time_s"])} if "start_time_s" in s else {}),
            **{k: s[k] for k in ("latency_mode", "deadline_misses") if k in s},
            "collided": s["collided"], "min_clearance_mm": 1e3 * s["min_clearance_m"],
            "reached_target": s["reached_target"], "solver_failures": s["solver_failures"],
            "iterations_median": s["iterations"]["median"]}


def _run_device(subject, N: int, log) -> dict[str, Any]:
    """The device row at horizon N: one warm-up swing, one measured (:func:`device_row`)."""
    sc = device_scenario(N)
    loop = ClosedLoop(subject, sc)
    loop.run(progress=False)  # warm-up: compiled code loaded, caches filled
    r = loop.run(progress=False)
    row = device_row(N, sc.controller.dt_s, r)
    log(_fmt_device(row))
    return row


def _run_ours(subject, N: int, log) -> dict[str, OurRun]:
    """Our :data:`RUNS` at horizon N, each one warm-up swing and one measured swing."""
    runs = {}
    for label, solver, qp in RUNS:
        sc = _bench_scenario(N, solver, qp)
        loop = ClosedLoop(subject, sc)
        loop.run(progress=False)  # warm-up: compiled code loaded, caches filled
        r = loop.run(progress=False)
        row = _swing_row(solver, N, sc.controller.dt_s, r)
        if solver == "rti":
            row["qp"] = loop.controller.solver.backend
        runs[label] = OurRun(loop, r, row)
        log(_fmt(row))
    return runs


def _compare_rti_with_ipopt(runs: dict[str, OurRun], N: int, log) -> None:
    """Add to both RTI rows their largest toe-path gap to Ipopt's swing [mm] and their
    speed-up over Ipopt (ratio of the median per-step times)."""
    ipopt = runs["ipopt"]
    for label in ("rti", "rti-condensed"):
        ours = runs[label]
        gap = _path_gap(_toe(ours.result), _toe(ipopt.result))
        ours.row["toe_path_gap_to_ipopt_mm"] = 1e3 * gap
        speedup = ipopt.row["per_step"]["median_ms"] / ours.row["per_step"]["median_ms"]
        ours.row["speedup_over_ipopt"] = speedup
        log(f"  N={N}: {label} toe path within {1e3 * gap:.3f} mm of Ipopt's; "
            f"{speedup:.0f}x faster per step")


def _acados_bench_rows(N: int, ref: dict, runs: dict[str, OurRun], log) -> list[dict]:
    """The acados rows at horizon N (:func:`acados_rows_in_own_process`), each with its
    toe-path gaps to our Ipopt's and RTI's swings [mm] and the per-step time ratios."""
    if N > ACADOS_FULL_MAX_N:
        log(f"  acados full condensing skipped at N = {N} (> {ACADOS_FULL_MAX_N}: "
            "its dense QP failed from N = 40)")
    ipopt, out = runs["ipopt"], []
    for cond, row in acados_rows_in_own_process(N, ref).items():
        toe = np.asarray(row.pop("toe"))
        row["toe_path_gap_to_ipopt_mm"] = 1e3 * _path_gap(toe, _toe(ipopt.result))
        row["toe_path_gap_to_rti_mm"] = 1e3 * _path_gap(toe, _toe(runs["rti"].result))
        row["speedup_over_ipopt"] = ipopt.row["per_step"]["median_ms"] / row[
            "per_step"]["median_ms"]
        for label, key in (("rti", "ours_rti_over_acados"),
                           ("rti-condensed", "ours_condensed_rti_over_acados")):
            row[key] = runs[label].row["per_step"]["median_ms"] / row["per_step"]["median_ms"]
        out.append(row)
        c = row["first_step_vs_ipopt"]
        log(_fmt(row) + f" [{cond} condensing]")
        log(f"    feedback {row['feedback']['median_ms']:.2f} ms, preparation "
            f"{row['preparation']['median_ms']:.2f} ms; ours (RTI) takes "
            f"{row['ours_rti_over_acados']:.2f}x its time per step; toe path within "
            f"{row['toe_path_gap_to_ipopt_mm']:.2f} mm of Ipopt's "
            f"({row['toe_path_gap_to_rti_mm']:.3f} mm of RTI's); first step vs Ipopt: "
            f"|du0| {c['u0_max_abs_diff']:.1e}, toe {c['toe_path_gap_mm']:.4f} mm "
            f"({'agrees' if c['agrees'] else 'DISAGREES'}); vs our GN-SQP fixed point "
            f"|du0| {c.get('u0_max_abs_diff_to_our_sqp', np.nan):.1e}")
    return out


def _do_mpc_entry(runs: dict[str, OurRun], peer_steps: int, ref: dict | None,
                  log) -> dict | None:
    """do-mpc on the N = 20 OCP for ``peer_steps`` steps (:func:`peer_do_mpc`), with our
    Ipopt's and RTI's median over the same first steps against its; None without do-mpc."""
    log("  peer: do-mpc on the same OCP …")
    res = peer_do_mpc(runs["ipopt"].loop, peer_steps, ref)
    if res is None:
        log("  peer skipped: do-mpc not installed (pip install -e '.[bench]')")
        return None
    ours = 1e3 * np.median(runs["ipopt"].result["solve_time_s"][:peer_steps])
    res["ours_ipopt_first_steps_median_ms"] = float(ours)
    res["ours_over_peer"] = float(ours / res["per_step"]["median_ms"])
    rti_ms = 1e3 * np.median(runs["rti"].result["solve_time_s"][:peer_steps])
    res["ours_rti_over_peer"] = float(rti_ms / res["per_step"]["median_ms"])
    log(f"  do-mpc {res['per_step']['median_ms']:.1f} ms/step; ours (Ipopt) "
        f"{ours:.1f} ms = {res['ours_over_peer']:.2f}x, ours (RTI) "
        f"{res['ours_rti_over_peer']:.4f}x")
    c = res.get("first_step_vs_ipopt")
    if c is not None:
        verdict = "agrees" if c["agrees"] else "DISAGREES"
        log(f"  do-mpc first step vs Ipopt: |du0| {c['u0_max_abs_diff']:.1e}, toe "
            f"{c['toe_path_gap_mm']:.4f} mm ({verdict}; do-mpc's Ipopt: "
            f"{c['peer_status']}, {c['peer_iterations']} iterations)")
    return res


#: The series of the growth fit: name -> (solver, RTI QP backend or acados condensing).
#: acados's entry is its full-condensing row (like our condensed RTI); the partial one is
#: "acados-partial".
GROWTH_SERIES = {"ipopt": ("ipopt", None), "rti": ("rti", "hpipm"),
                 "rti-condensed": ("rti", "condensed"), "acados": ("acados", "full"),
                 "acados-partial": ("acados", "partial")}


def _growth(rows: list[dict], log) -> dict[str, dict]:
    """Per series with at least two horizons, the least-squares fit t ≈ c·N^k of the median
    per-step time t [ms] (on log t, log N)."""
    growth: dict[str, dict] = {}
    for name, (solver, cond) in GROWTH_SERIES.items():
        sel = [r for r in rows if r["solver"] == solver
               and r.get("condensing", r.get("qp")) == cond]
        Ns = np.array([r["N"] for r in sel], float)
        t = np.array([r["per_step"]["median_ms"] for r in sel])
        if len(Ns) >= 2:
            slope, icpt = np.polyfit(np.log(Ns), np.log(t), 1)
            growth[name] = {"exponent": float(slope),
                            "model": f"t ≈ {np.exp(icpt):.3g} ms · N^{slope:.2f}"}
            if solver == "acados":
                growth[name]["condensing"] = cond
            elif cond is not None:
                growth[name]["qp"] = cond
            log(f"  {name}: per-step time grows as N^{slope:.2f}")
    return growth


def run_bench(out_dir: str | Path, horizons=HORIZONS, peer: bool = True, peer_steps: int = 10,
              log=print) -> dict:
    """Run the benchmark, print the rows and write ``bench.json`` and ``report.md``
    (:func:`bench_report` of the JSON as written, so the report holds nothing the JSON does
    not). ``peer_steps``: how many steps do-mpc runs (at N = 20). Measures compiled code: what
    is not cached is compiled first."""
    with waiting():
        return _run_bench(out_dir, horizons, peer, peer_steps, log)


def _run_bench(out_dir: str | Path, horizons, peer: bool, peer_steps: int, log) -> dict:
    subject = load_subject(subject_path("example"))
    rows: list[dict[str, Any]] = []
    results = _bench_header(horizons, peer, peer_steps)
    t_start = time.perf_counter()
    acados_ok = _acados_available(results, log) if peer else False
    device: list[dict[str, Any]] = []
    for N in horizons:
        runs = _run_ours(subject, N, log)
        rows += [run.row for run in runs.values()]
        device.append(_run_device(subject, N, log))
        _compare_rti_with_ipopt(runs, N, log)
        # the peers' first-step reference: the acados peer's at every N, do-mpc's at N = 20
        ref = first_step_ipopt(runs["ipopt"].loop) if peer and (acados_ok or N == 20) else None
        if ref is not None and acados_ok:
            rows += _acados_bench_rows(N, ref, runs, log)
        if peer and N == 20:
            res = _do_mpc_entry(runs, peer_steps, ref, log)
            if res is not None:
                results["peer_do_mpc_N20"] = res
    results["rows"] = rows
    results["device_rows"] = device
    results["growth"] = _growth(rows, log)
    results["machine"]["end"] = moment()
    results["machine"]["wall_time_s"] = round(time.perf_counter() - t_start, 1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(results, indent=2) + "\n"
    write_text_atomic(out / "bench.json", text)
    write_text_atomic(out / "report.md", bench_report(json.loads(text)))
    log(f"wrote {out / 'bench.json'} and {out / 'report.md'}")
    return results


#: The marker comments around a generated block in a hand-written markdown file; the opening
#: one names the committed JSON the block is generated from.
GENERATED_OPEN = "<!-- generated: {source} -->"
GENERATED_CLOSE = "<!-- /generated -->"
#: The committed bench run docs/speed.md is generated from (relative to the repository root).
COMMITTED_BENCH = "experiments/bench/bench.json"


def _ms(x: float | None) -> str:
    """A time in ms to the docs' precision: three significant figures at most, integers
    from 100 ms on (the spread between swings is larger than a digit more)."""
    if x is None or not np.isfinite(x):
        return "–"
    return f"{x:.0f}" if x >= 100 else f"{x:.1f}" if x >= 1 else f"{x:.2f}"


def _pick(rows: list[dict], N: int, solver: str, variant: str | None) -> dict | None:
    """The row of ``solver`` at horizon N; ``variant`` is the RTI QP backend or acados's
    condensing (None for Ipopt)."""
    for r in rows:
        if r["solver"] == solver and r["N"] == N and r.get("condensing", r.get("qp")) == variant:
            return r
    return None


def _spread(st: dict | None) -> str:
    """A per-step record as 'median / p99 / max ms'; a bench.json from before p99 and max
    were recorded gives 'median / p95 ms' (its settings line says so)."""
    if st is None:
        return "–"
    if "p99_ms" not in st:
        return f"{_ms(st['median_ms'])} / {_ms(st['p95_ms'])} ms"
    return f"{_ms(st['median_ms'])} / {_ms(st['p99_ms'])} / {_ms(st['max_ms'])} ms"


def _cell(row: dict | None, split: bool = False, missing: str = "–") -> str:
    """'median / p99 / max ms' (:func:`_spread`), with the preparation + feedback medians if
    ``split`` and the fallbacks (steps whose solve failed) if any."""
    if row is None:
        return missing
    out = _spread(row["per_step"])
    if split:
        out += f" ({_ms(row['preparation']['median_ms'])} + {_ms(row['feedback']['median_ms'])})"
    if row["solver_failures"]:
        out += f", {row['solver_failures']} fallbacks"
    return out


#: The series of the per-step table: (column heading, solver, variant, prep + feedback split).
_OURS = (("Ipopt", "ipopt", None, False),
         ("our RTI, HPIPM (prep + feedback)", "rti", "hpipm", True),
         ("our RTI, condensed ProxQP", "rti", "condensed", False))
_PEERS = (("acados SQP-RTI, partial condensing (prep + feedback)", "acados", "partial", True),
          ("acados, full condensing", "acados", "full", False))


def _horizons(results: dict) -> list[int]:
    return sorted({int(r["N"]) for r in results["rows"]})


def _has_acados(results: dict) -> bool:
    return any(r["solver"] == "acados" for r in results["rows"])


def speed_table(results: dict) -> str:
    """The per-step table of a bench run (markdown, no trailing newline): per horizon N the
    median / p99 / max controller time per step [ms] of each solver over the whole disturbed
    swing;
    with the acados peer, its two condensings and our RTI's median over acados partial's."""
    rows = results["rows"]
    acados = _has_acados(results)
    cols = _OURS + (_PEERS if acados else ())
    head = ["N"] + [c[0] for c in cols] + (["ours (HPIPM) ÷ acados partial"] if acados else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for N in _horizons(results):
        cells = [str(N)]
        for _, solver, variant, split in cols:
            missing = "not run" if solver == "acados" else "–"
            cells.append(_cell(_pick(rows, N, solver, variant), split, missing))
        if acados:
            part = _pick(rows, N, "acados", "partial")
            ratio = None if part is None else part.get("ours_rti_over_acados")
            cells.append("–" if ratio is None else f"{ratio:.2f}×")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def device_table(results: dict) -> str:
    """The device rows (markdown, no trailing newline; "" for a bench.json without them): per
    horizon N, median / p99 / max [ms] of the device's whole work per period (cycle), of the
    latency from a measurement to its command and of the solver's part, the steps whose
    cycle ran past the control step and past half of it, the first step's cycle and the
    swing's outcome."""
    device = results.get("device_rows")
    if not device:
        return ""
    dt_ms = 1e3 * results.get("settings", {}).get("dt_s", float("nan"))
    head = ["N", "cycle (the period's work)", "latency (measurement → command)",
            "solver (prep + feedback)", f"cycles > {dt_ms:g} ms", f"cycles > {dt_ms / 2:g} ms",
            "first step's cycle", "first plan, before toe-off", "collided",
            "min clearance [mm]", "fallbacks"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in sorted(device, key=lambda r: r["N"]):
        solver = (_spread(r["solve"]) + f" ({_ms(r['preparation']['median_ms'])} + "
                  f"{_ms(r['feedback']['median_ms'])})")
        lines.append("| " + " | ".join([
            str(r["N"]), _spread(r["cycle"]), _spread(r["latency"]), solver,
            f"{r['cycle_over_period']} of {r['steps']}",
            f"{r['cycle_over_half_period']} of {r['steps']}",
            f"{_ms(r['first_step']['cycle_ms'])} ms",
            f"{_ms(r['start_ms'])} ms" if "start_ms" in r else "–",
            "yes" if r["collided"] else "no",
            f"{r['min_clearance_mm']:+.2f}", str(r["solver_failures"])]) + " |")
    return "\n".join(lines)


def _device_lines(results: dict) -> list[str]:
    """The device section's text before its table (markdown lines; none without rows)."""
    if not results.get("device_rows"):
        return []
    d = results.get("settings", {}).get("device")
    what = ("the default scenario" if not d else
            f"the default scenario: {d['solver'].upper()} on {d['qp']}, safety form "
            f"`{d['safety']}`, estimator `{d['estimator']}`, margins κ = {d['margin_kappa']:g}, "
            f"joint encoders with noise {d['sensing']['q_noise_rad']:g} rad and "
            f"{d['sensing']['dq_noise_rad_s']:g} rad/s, "
            f"{1e3 * d['sensing']['delay_s']:g} ms late")
    return [f"The device's loop ({what}): one disturbed swing per N after a warm-up swing. "
            "The cycle is everything the device computes per period (the estimator's update "
            "and prediction, the solver's feedback and next preparation, the margins); the "
            "latency is the part between a measurement and its command (the estimator's "
            "update and the solver's feedback). Times are median / p99 / max per step; the "
            "first step's cycle is also given apart, and the first plan's preparation before "
            "toe-off, which is not a step's."]


def acados_time_table(results: dict) -> str:
    """acados's two times per row (markdown, no trailing newline; "" without acados rows):
    per step, median / p99 / max [ms] through its Python wrapper (what the bench's other
    tables give) and by its own ``time_tot``, the feedback phase's medians of both, and its
    QP settings (tolerance, iteration cap, how many feedback QPs reached it)."""
    rows = [r for r in results["rows"] if r["solver"] == "acados"]
    if not rows:
        return ""
    head = ["N", "condensing", "through the Python wrapper (prep + feedback)",
            "acados's own time_tot (prep + feedback)", "QP tolerance, iteration cap",
            "QPs at the cap"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in sorted(rows, key=lambda r: (r["N"], r["condensing"])):
        own = r.get("own_time_tot")
        wrapper = (_spread(r["per_step"]) + f" ({_ms(r['preparation']['median_ms'])} + "
                   f"{_ms(r['feedback']['median_ms'])})")
        mine = "not recorded" if own is None else (
            _spread(own["per_step"]) + f" ({_ms(own['preparation']['median_ms'])} + "
            f"{_ms(own['feedback']['median_ms'])})")
        qp = ("not recorded" if "qp_tol" not in r
              else f"{r['qp_tol']:g}, {r['qp_iter_max']}")
        lines.append("| " + " | ".join([
            str(r["N"]), r["condensing"], wrapper, mine, qp,
            str(r.get("qp_iter_cap_reached", "–"))]) + " |")
    return "\n".join(lines)


def outcome_table(results: dict) -> str:
    """Per row what the swing did (markdown, no trailing newline): real-time factor (median
    per-step time ÷ control step), collision, smallest toe clearance [mm], landing reached,
    fallbacks, median solver iterations per step, largest toe-path gap to Ipopt's [mm] and
    the median speed-up over Ipopt."""
    head = ["N", "solver", "real-time factor", "collided", "min clearance [mm]", "reached",
            "fallbacks", "iterations (median)", "toe path gap to Ipopt [mm]", "× Ipopt's speed"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = {(s, v): i for i, (_, s, v, _) in enumerate(_OURS + _PEERS)}
    for r in sorted(results["rows"], key=lambda r: (r["N"], order.get(
            (r["solver"], r.get("condensing", r.get("qp"))), 99))):
        variant = r.get("condensing", r.get("qp"))
        gap, speed = r.get("toe_path_gap_to_ipopt_mm"), r.get("speedup_over_ipopt")
        lines.append("| " + " | ".join([
            str(r["N"]), r["solver"] + (f" ({variant})" if variant else ""),
            f"{r['real_time_factor']:.3f}", "yes" if r["collided"] else "no",
            f"{r['min_clearance_mm']:+.2f}", "yes" if r["reached_target"] else "no",
            str(r["solver_failures"]), f"{r['iterations_median']:g}",
            "–" if gap is None else f"{gap:.3f}", "–" if speed is None else f"{speed:.1f}×",
        ]) + " |")
    return "\n".join(lines)


def machine_lines(results: dict) -> list[str]:
    """Where and when the bench ran, and how loaded the machine was (markdown lines); "not
    recorded" for a bench.json older than these fields."""
    m = results.get("machine")
    if not m:
        return ["Machine, date and load: not recorded in this bench.json."]
    v, git = m.get("versions", {}), m.get("git")
    commit = ("no git checkout" if not git else f"hneuro commit `{git['commit'][:12]}`"
              + (" with uncommitted changes to tracked files" if git["dirty"] else ""))
    start, end = m["start"], m.get("end", {})

    def load(x: dict) -> str:
        return " / ".join(f"{a:.2f}" for a in x["loadavg"]) if x else "–"

    return [f"Machine: {m['cpu_model']}, {m['cpu_count']} CPUs, {m['platform']}, Python "
            f"{m['python']}; casadi {v.get('casadi')}, pinocchio {v.get('pinocchio')}, numpy "
            f"{v.get('numpy')}; {commit}.",
            f"Run: {start['time_utc']} to {end.get('time_utc', '–')} "
            f"({m.get('wall_time_s', '–')} s); load average (1 / 5 / 15 min) {load(start)} at "
            f"the start, {load(end)} at the end. The bench runs on one core and adds ~1 to the "
            f"end's load: with {m['cpu_count']} CPUs, a 1-minute load above "
            f"{m['cpu_count'] - 1} at the start or {m['cpu_count']} at the end means other "
            "processes competed for the cores, and the times are inflated."]


def _settings_line(results: dict) -> str:
    st = results.get("settings")
    if not st:
        return "Settings: not recorded in this bench.json."
    peers = "with the peers" if st["peer"] else "without the peers (`--no-peer`)"
    spread = ("median / p99 / max" if all("p99_ms" in r["per_step"] for r in results["rows"])
              else "median / p95 (this bench.json has no p99 or max)")
    return (f"Subject `{st['subject']}`, {st['scenario']} scenario, safety form "
            f"`{st['safety']}`, control step {1e3 * st['dt_s']:g} ms, horizons "
            f"{', '.join(map(str, st['horizons']))}, {peers}. Each row is the whole disturbed "
            f"swing after one warm-up swing; times are {spread} controller time per step.")


def _growth_lines(results: dict) -> list[str]:
    g = results.get("growth", {})
    if not g:
        return ["Growth: fewer than two horizons, not fitted."]
    return ["Per-step time against N (least squares on log t, log N): "
            + "; ".join(f"{name} {e['model']}" for name, e in g.items()) + "."]


def _peer_lines(results: dict) -> list[str]:
    out = []
    ac = results.get("peer_acados")
    if ac and "skipped" in ac:
        out.append(f"acados: skipped ({ac['skipped']}).")
    checks = [r for r in results["rows"] if r["solver"] == "acados"]
    if checks:
        out += ["", "acados per step, through its Python wrapper (the per-step table's times: "
                "the wrapper's per-stage `set` and `get` calls included) and by its own C "
                "timer, `time_tot` (the preparation's SQP iterations and phase plus the "
                "feedback phase); its HPIPM at our RTI's QP tolerance and iteration cap:", "",
                acados_time_table(results)]
        out += ["", "acados's first step against our Ipopt's (tolerances: "
                f"|Δu₀| ≤ {CROSS_CHECK_U0_TOL:g}, toe path ≤ {CROSS_CHECK_TOE_MM:g} mm):", "",
                "| N | condensing | max abs Δu₀ | toe path gap [mm] | agrees | Δu₀ to our GN-SQP "
                "| toe gap to RTI's swing [mm] |", "|---|---|---|---|---|---|---|"]
        for r in sorted(checks, key=lambda r: (r["N"], r["condensing"])):
            c = r["first_step_vs_ipopt"]
            sqp = c.get("u0_max_abs_diff_to_our_sqp")
            out.append(f"| {r['N']} | {r['condensing']} | {c['u0_max_abs_diff']:.1e} | "
                       f"{c['toe_path_gap_mm']:.4f} | {'yes' if c['agrees'] else 'no'} | "
                       f"{'–' if sqp is None else f'{sqp:.1e}'} | "
                       f"{r['toe_path_gap_to_rti_mm']:.3f} |")
    dm = results.get("peer_do_mpc_N20")
    if dm:
        line = (f"do-mpc {dm['do_mpc_version']} at N = 20, first {dm['n_steps']} steps: "
                f"{_ms(dm['per_step']['median_ms'])} ms per step (median); ours: Ipopt "
                f"{dm['ours_over_peer']:.3g}× and RTI {dm['ours_rti_over_peer']:.3g}× its time.")
        c = dm.get("first_step_vs_ipopt")
        if c:
            line += (f" First step against our Ipopt's: |Δu₀| {c['u0_max_abs_diff']:.1e}, toe "
                     f"path {c['toe_path_gap_mm']:.4f} mm ({'agrees' if c['agrees'] else 'differs'}"
                     f"; do-mpc's Ipopt {c['peer_status']}, {c['peer_iterations']} iterations).")
        out += ["", line]
    elif results.get("settings", {}).get("peer") is False:
        out.append("Peers (acados, do-mpc): not run.")
    return out


def bench_report(results: dict) -> str:
    """The bench's report (markdown, ends in a newline), a pure function of ``bench.json``'s
    contents: settings, machine and load, the per-step table (:func:`speed_table`), each
    row's outcome, the growth with N and the peers' cross-checks."""
    lines = ["# Speed: `hneuro bench`", "",
             "Generated from `bench.json` by `hneuro.studies.bench.bench_report`; do not edit "
             "(prose goes in notes.md).", "", _settings_line(results), "",
             *machine_lines(results), "", "## Per-step time", "", speed_table(results), "",
             *_growth_lines(results)]
    if results.get("device_rows"):
        lines += ["", "## The device's loop", "", *_device_lines(results), "",
                  device_table(results)]
    lines += ["", "## Outcome per row", "", outcome_table(results)]
    peers = _peer_lines(results)
    while peers and not peers[0]:  # the section's own blank line is there already
        peers.pop(0)
    if peers:
        lines += ["", "## Peers", "", *peers]
    return "\n".join(lines) + "\n"


def docs_speed_block(path: str | Path, source: str = COMMITTED_BENCH) -> str:
    """docs/speed.md's generated block from the bench.json at ``path`` (``source`` is the name
    the opening marker gives it): the markers, the settings, machine and load lines, the
    per-step table, the growth line, and where the bench.json has them the device rows and
    acados's two times. No trailing newline."""
    results = json.loads(Path(path).read_text())
    body = [_settings_line(results), "", *machine_lines(results), "", speed_table(results), "",
            *_growth_lines(results)]
    if results.get("device_rows"):
        body += ["", *_device_lines(results), "", device_table(results)]
    if _has_acados(results):
        body += ["", "acados per step through its Python wrapper and by its own `time_tot`:", "",
                 acados_time_table(results)]
    return "\n".join([GENERATED_OPEN.format(source=source), *body, GENERATED_CLOSE])


def generated_block(text: str) -> str:
    """The one generated block of a markdown text, markers included; ValueError if there is
    not exactly one."""
    start = text.find("<!-- generated: ")
    end = text.find(GENERATED_CLOSE)
    if start < 0 or end < start or text.find("<!-- generated: ", start + 1) >= 0:
        raise ValueError("expected exactly one '<!-- generated: … -->' … "
                         f"'{GENERATED_CLOSE}' block")
    return text[start:end + len(GENERATED_CLOSE)]


def update_docs_speed(docs: str | Path, path: str | Path, source: str = COMMITTED_BENCH) -> bool:
    """Replace the generated block of the markdown file ``docs`` by :func:`docs_speed_block`
    of ``path``; returns whether the file changed. The hand-written text around it stays."""
    docs = Path(docs)
    text = docs.read_text()
    new = text.replace(generated_block(text), docs_speed_block(path, source))
    if new != text:
        write_text_atomic(docs, new)
    return new != text


def _fmt(row: dict) -> str:
    step = row["per_step"]
    name = row["solver"] + (f"/{row['qp']}" if "qp" in row else "")
    return (f"{name:>13} N={row['N']:>3}: per step median {step['median_ms']:8.2f} ms, p99"
            f" {step['p99_ms']:8.2f} ms, max {step['max_ms']:8.2f} ms, real-time factor "
            f"{row['real_time_factor']:.3f}; collided={row['collided']} clearance "
            f"{row['min_clearance_mm']:+.2f} mm, failures {row['solver_failures']}")


def _fmt_device(row: dict) -> str:
    c, lat = row["cycle"], row["latency"]
    return (f"       device N={row['N']:>3}: cycle median {c['median_ms']:8.2f} ms, p99 "
            f"{c['p99_ms']:8.2f} ms, max {c['max_ms']:8.2f} ms (first step "
            f"{row['first_step']['cycle_ms']:.1f} ms); latency median {lat['median_ms']:.2f} "
            f"ms, p99 {lat['p99_ms']:.2f} ms, max {lat['max_ms']:.2f} ms; cycles over the "
            f"period {row['cycle_over_period']} of {row['steps']}; collided={row['collided']}")


if __name__ == "__main__":  # the acados peer's own process: --acados-rows N REF_PICKLE OUT_JSON
    if len(sys.argv) != 5 or sys.argv[1] != "--acados-rows":
        sys.exit("usage: python -m hneuro.studies.bench --acados-rows N REF_PICKLE OUT_JSON")
    rows = acados_rows(int(sys.argv[2]), pickle.loads(Path(sys.argv[3]).read_bytes()))
    write_text_atomic(Path(sys.argv[4]), json.dumps(rows, default=float) + "\n")
