"""``hneuro bench``: per-step cost of Ipopt and RTI on the paper scenario, and a peer.

One process, one machine: for each horizon N the disturbed paper swing (robust ZCBFs) is run with
Ipopt and with RTI; the table gives median and p95 per-step time, the real-time factor (per-step
time / control step), the closed-loop outcome, and the largest toe-path gap between the two. The
peer is do-mpc (optional ``bench`` extra) solving the very same OCP — same casadi dynamics (the
RK4 interval map), stage and terminal costs and sub-step barrier rows with linear soft-constraint
penalties — on the same plant for the first steps of the swing. Speed is measured here, never in
the test suite.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import casadi as cs
import numpy as np

from hneuro.io.atomic import write_text_atomic
from hneuro.io.bundled import subject_path
from hneuro.io.scenario import NO_DISTURBANCE, Scenario
from hneuro.io.subject import load_subject
from hneuro.model.plant import Plant
from hneuro.sim.closedloop import ClosedLoop

HORIZONS = (10, 20, 40)


def _stats_ms(x) -> dict[str, float]:
    x = 1e3 * np.asarray(x, float)
    return {"median_ms": float(np.median(x)), "p95_ms": float(np.percentile(x, 95))}


def _toe(result) -> np.ndarray:
    return np.column_stack([result["x_toe"], result["z_toe"]])


def _path_gap(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    return float(np.max(np.linalg.norm(a[:n] - b[:n], axis=1)))


def peer_do_mpc(loop: ClosedLoop, n_steps: int) -> dict | None:
    """The same OCP in do-mpc, closed loop on the same (undisturbed) plant for ``n_steps``."""
    try:
        with warnings.catch_warnings():  # do-mpc announces every optional feature it lacks
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError:
        return None
    ctl = loop.controller
    desc = ctl.solver.desc
    path = desc.path_constraint
    if path is None:  # the controller's OCP always has its barrier rows
        raise ValueError("peer_do_mpc needs an OCP with path constraints")
    F = ctl.solver.integrator  # the very discretization our solvers plan with
    model = do_mpc.model.Model("discrete", "SX")
    x = model.set_variable("_x", "x", (desc.nx, 1))
    u = model.set_variable("_u", "u", (desc.nu, 1))
    p = model.set_variable("_tvp", "p", (desc.np_, 1))
    x_end, X_sub = F(x, u, p)
    model.set_rhs("x", x_end)
    r = desc.stage_residual(x, u, p, x_end)
    model.set_expression("lterm", 0.5 * cs.sumsqr(r))
    model.set_expression("mterm", 0.5 * cs.sumsqr(desc.terminal_residual(x, p)))
    prev = [x] + [X_sub[:, j] for j in range(desc.n_sub - 1)]
    c = cs.vertcat(*[desc.path_at(X_sub[:, j], u, p, (j + 1) / desc.n_sub, prev[j])
                     for j in range(desc.n_sub)])
    model.set_expression("cbf", -c)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = desc.N
    mpc.settings.t_step = desc.dt
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                "ipopt.max_iter": 100, "ipopt.tol": 1e-6}
    mpc.set_objective(lterm=model.aux["lterm"], mterm=model.aux["mterm"])
    mpc.set_rterm(u=np.zeros(desc.nu))
    mpc.bounds["lower", "_u", "u"] = desc.u_lb
    mpc.bounds["upper", "_u", "u"] = desc.u_ub
    mpc.set_nl_cons("cbf", model.aux["cbf"], ub=np.zeros(c.numel()), soft_constraint=True,
                    penalty_term_cons=desc.slack_weight)
    tvp = mpc.get_tvp_template()

    def tvp_fun(t_now):
        k = int(np.round(float(np.ravel(t_now)[0]) / desc.dt))
        for j in range(desc.N + 1):
            tvp["_tvp", j, "p"] = ctl.P_all[min(k + j, len(ctl.P_all) - 1)]
        return tvp

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    plant = Plant(loop.system, NO_DISTURBANCE, dt_int=loop.scenario.plant_dt_s)
    plant.reset(loop.initial_state())
    mpc.x0 = plant.state
    mpc.set_initial_guess()
    times = []
    for _ in range(n_steps):
        t0 = time.perf_counter()
        u0 = np.asarray(mpc.make_step(plant.state.copy())).ravel()
        times.append(time.perf_counter() - t0)
        plant.step(np.clip(u0, desc.u_lb, desc.u_ub), desc.dt)
    return {"per_step": _stats_ms(times), "n_steps": n_steps,
            "do_mpc_version": getattr(do_mpc, "__version__", "?")}


def run_bench(out_dir: str | Path, horizons=HORIZONS, peer: bool = True, peer_steps: int = 10,
              log=print) -> dict:
    """Run the benchmark, print the table and write ``bench.json``."""
    subject = load_subject(subject_path("example"))
    base = Scenario()
    rows: list[dict[str, Any]] = []
    results: dict[str, Any] = {}
    for N in horizons:
        sc = replace(base, controller=replace(base.controller, horizon=N))
        runs = {}
        for solver in ("ipopt", "rti"):
            loop = ClosedLoop(subject, sc, solver=solver)
            loop.run(progress=False)  # warm-up: compiled code loaded, caches filled
            r = loop.run(progress=False)
            s = r.summary
            step_t = np.asarray(r["solve_time_s"][:-1])
            row = {"solver": solver, "N": N, "per_step": _stats_ms(step_t),
                   "real_time_factor": float(np.median(step_t) / sc.controller.dt_s),
                   "collided": s["collided"], "min_clearance_mm": 1e3 * s["min_clearance_m"],
                   "reached_target": s["reached_target"], "solver_failures": s["solver_failures"],
                   "iterations_median": s["iterations"]["median"],
                   "feedback": _stats_ms(r["feedback_time_s"][:-1]),
                   "preparation": _stats_ms(r["preparation_time_s"][:-1])}
            runs[solver] = (loop, r, row)
            rows.append(row)
            log(_fmt(row))
        gap = _path_gap(_toe(runs["rti"][1]), _toe(runs["ipopt"][1]))
        runs["rti"][2]["toe_path_gap_to_ipopt_mm"] = 1e3 * gap
        speedup = runs["ipopt"][2]["per_step"]["median_ms"] / runs["rti"][2]["per_step"][
            "median_ms"]
        runs["rti"][2]["speedup_over_ipopt"] = speedup
        log(f"  N={N}: RTI toe path within {1e3 * gap:.2f} mm of Ipopt's; RTI {speedup:.0f}x "
            f"faster per step")
        if peer and N == 20:
            log("  peer: do-mpc on the same OCP …")
            res = peer_do_mpc(runs["ipopt"][0], peer_steps)
            if res is None:
                log("  peer skipped: do-mpc not installed (pip install -e '.[bench]')")
            else:
                ours = 1e3 * np.median(runs["ipopt"][1]["solve_time_s"][:peer_steps])
                res["ours_ipopt_first_steps_median_ms"] = float(ours)
                res["ours_over_peer"] = float(ours / res["per_step"]["median_ms"])
                rti_ms = 1e3 * np.median(runs["rti"][1]["solve_time_s"][:peer_steps])
                res["ours_rti_over_peer"] = float(rti_ms / res["per_step"]["median_ms"])
                results["peer_do_mpc_N20"] = res
                log(f"  do-mpc {res['per_step']['median_ms']:.1f} ms/step; ours (Ipopt) "
                    f"{ours:.1f} ms = {res['ours_over_peer']:.2f}x, ours (RTI) "
                    f"{res['ours_rti_over_peer']:.4f}x")
    results["rows"] = rows
    results["growth"] = {}
    for solver in ("ipopt", "rti"):
        Ns = np.array([r["N"] for r in rows if r["solver"] == solver], float)
        t = np.array([r["per_step"]["median_ms"] for r in rows if r["solver"] == solver])
        if len(Ns) >= 2:
            slope, icpt = np.polyfit(np.log(Ns), np.log(t), 1)
            results["growth"][solver] = {"exponent": float(slope),
                                         "model": f"t ≈ {np.exp(icpt):.3g} ms · N^{slope:.2f}"}
            log(f"  {solver}: per-step time grows as N^{slope:.2f}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "bench.json", json.dumps(results, indent=2) + "\n")
    log(f"wrote {out / 'bench.json'}")
    return results


def _fmt(row: dict) -> str:
    step = row["per_step"]
    return (f"{row['solver']:>5} N={row['N']:>3}: per step median {step['median_ms']:8.2f} ms, p95"
            f" {step['p95_ms']:8.2f} ms, real-time factor "
            f"{row['real_time_factor']:.3f}; collided={row['collided']} clearance "
            f"{row['min_clearance_mm']:+.2f} mm, failures {row['solver_failures']}")
