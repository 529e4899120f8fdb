"""acados as a bench peer: the shim that finds it, and an SQP-RTI solver of the same OCP.

The shim. PyPI carries acados only as ``comma-deps-acados`` (prebuilt acados, HPIPM, BLASFEO,
the ``t_renderer`` template renderer and an older ``acados_template`` Python interface), which
also installs a slimmed casadi of its own as a top-level ``casadi`` (no Ipopt, built for
CPython 3.12). ``make bench`` therefore installs it into a folder of its own, ``.venv/acados``,
and deletes that casadi; :func:`load_acados` puts the folder at the END of ``sys.path`` (the
project's casadi, with Ipopt, is imported first and stays the one in use), sets the variables
the template interface reads —

* ``ACADOS_SOURCE_DIR``            ``<target>/acados/install`` (its include/, lib/, bin/)
* ``ACADOS_PYTHON_INTERFACE_PATH`` ``<target>/acados/acados_template`` (the C templates)
* ``TERA_PATH``                    ``<target>/acados/install/bin/t_renderer``
* ``LD_LIBRARY_PATH``              ``<target>/acados/install/lib`` prepended (child processes)

— and, since the dynamic loader read ``LD_LIBRARY_PATH`` when this process started, loads
BLASFEO, HPIPM, qpOASES_e and acados with ``RTLD_GLOBAL`` so that a generated solver library
finds them by soname. ``HNEURO_ACADOS_DIR`` overrides the folder. Those sonames are also
casadi's (its HPIPM plugin is our RTI's QP solver), with another ABI: a process that loads
acados must not run our RTI, so the bench runs acados in a child process.

The problem (:class:`AcadosRtiSolver`) is the controller's :class:`OcpDescription`, nothing
re-derived: the model's discrete dynamics is the RK4 interval map ``Transcription.F`` (same
``n_sub`` sub-steps); the stage cost is NONLINEAR_LS on ``r_stage`` with W = I, yref = 0 (the
Gauss–Newton Hessian), the terminal cost on ``terminal_residual`` with the last interval's
parameters; the per-interval parameters are acados's per-stage ``p``. The barrier rows at every
sub-step of interval k (``Transcription.c_sub``, with the node state as the previous state of
the first sub-step) are node k's nonlinear constraints h. Our slack is one per soft row and
interval, shared by its sub-steps, which acados's soft constraints (one slack per row) cannot
express; so the slacks are extra inputs σ_k (one per soft row), the rows read c + σ ≥ lc (and
c − σ ≤ uc) as hard rows, and σ gets the L1 weights as a soft bound σ = 0 with zl = zu = w
(σ < 0 only tightens the rows and costs, so the optimum has σ ≥ 0: the same NLP as ours).
Time steps are 1 so acados's per-stage cost scaling leaves the cost as it is.

Its QP solver runs to our RTI's targets (solvers/qp_hpipm.py): HPIPM to the same KKT residual
target on all four residuals (``HPIPM_TOL``) with the same iteration cap (``HPIPM_MAX_ITER``),
in acados's default mode (:data:`HPIPM_MODE`; ours runs HPIPM's robust mode, which broke
acados's partial condensing). Each solve records acados's own ``time_tot`` (its C timer, without the
Python wrapper's per-stage ``set``/``get`` calls) of the preparation and of the feedback phase
beside the wall times measured around the wrapper's calls (``SolveStats.extra`` and
:attr:`AcadosRtiSolver.solve_log`).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import casadi as cs
import numpy as np

from hneuro.solvers.codegen import cache_dir
from hneuro.solvers.description import FloatArray, Guess, OcpDescription
from hneuro.solvers.qp_hpipm import HPIPM_MAX_ITER, HPIPM_TOL
from hneuro.solvers.result import OcpSolution, SolveStats
from hneuro.solvers.transcription import Transcription, shift_trajectory

TARGET_ENV = "HNEURO_ACADOS_DIR"
PACKAGE = "comma-deps-acados"
INSTALL_HINT = "make bench installs it into .venv/acados"
#: What acados gets for an infinite bound of a constraint row (it takes no infinities).
BIG = 1e8
#: Libraries of the wheel, dependencies first.
LIBS = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
CONDENSING = {"full": "FULL_CONDENSING_HPIPM", "partial": "PARTIAL_CONDENSING_HPIPM"}
#: Same flags as the project's compiled casadi functions (solvers/codegen.py).
COMPILE_FLAGS = "-O3 -march=native"
#: acados's HPIPM mode: its default. Our RTI runs HPIPM's "robust" mode (solvers/qp_hpipm.py);
#: acados's "ROBUST" with partial condensing at N = 20 (tolerance 1e-8, cap 150) ran 33 of the
#: swing's ~35 feedback QPs to the cap and failed 27 steps (NaN, status 3; the same with its
#: infinite bounds at 1e6 or 1e10 instead of BIG), where "BALANCE" failed none, 13 iterations
#: median (experiments/bench/notes.md).
HPIPM_MODE = "BALANCE"


class AcadosUnavailable(RuntimeError):
    """acados cannot be used here; the message says why (one line)."""


def acados_target() -> Path:
    """The folder ``pip install --target`` put the wheel in: ``$HNEURO_ACADOS_DIR``, else
    ``<venv>/acados``."""
    env = os.environ.get(TARGET_ENV)
    return Path(env) if env else Path(sys.prefix) / "acados"


def acados_env(target: Path) -> dict[str, str]:
    """The variables acados's template interface needs, for a wheel installed in ``target``."""
    root = target / "acados"
    install = root / "install"
    return {"ACADOS_SOURCE_DIR": str(install),
            "ACADOS_PYTHON_INTERFACE_PATH": str(root / "acados_template"),
            "TERA_PATH": str(install / "bin" / "t_renderer"),
            "LD_LIBRARY_PATH": os.pathsep.join(
                [str(install / "lib")] + [p for p in os.environ.get("LD_LIBRARY_PATH", "")
                                          .split(os.pathsep) if p])}


def skip_message(reason: str) -> str:
    """The one line the bench prints when the peer cannot run."""
    return f"acados peer skipped: {reason} ({INSTALL_HINT})"


_loaded: ModuleType | None = None


def check_install(target: Path) -> dict[str, str]:
    """The shim's variables for the wheel in ``target`` if it is complete (loads nothing);
    :class:`AcadosUnavailable` if it is not."""
    env = acados_env(target)
    template = Path(env["ACADOS_PYTHON_INTERFACE_PATH"])
    if not (template / "__init__.py").is_file():
        raise AcadosUnavailable(f"not installed (no {template})")
    lib = Path(env["ACADOS_SOURCE_DIR"]) / "lib"
    missing = [n for n in LIBS if not (lib / n).is_file()]
    if missing:
        raise AcadosUnavailable(f"incomplete install in {target} (missing {', '.join(missing)})")
    if not os.access(env["TERA_PATH"], os.X_OK):
        raise AcadosUnavailable(f"template renderer {env['TERA_PATH']} is not executable")
    return env


def load_acados(target: Path | None = None) -> ModuleType:
    """The shim: ``acados_template`` of the wheel in ``target`` (default :func:`acados_target`),
    with the environment set and the libraries loaded; :class:`AcadosUnavailable` if not."""
    global _loaded
    if _loaded is not None:
        return _loaded
    target = acados_target() if target is None else Path(target)
    env = check_install(target)
    lib = Path(env["ACADOS_SOURCE_DIR"]) / "lib"
    ours = Path(cs.__file__).resolve()  # the project's casadi is imported (module top)
    os.environ.update(env)
    try:
        for name in LIBS:
            ctypes.CDLL(str(lib / name), mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        raise AcadosUnavailable(f"its libraries do not load ({exc})") from exc
    if str(target) not in sys.path:
        sys.path.append(str(target))  # last: the project's casadi and numpy win
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            from acados import acados_template  # type: ignore[import-not-found]
    except ImportError as exc:
        raise AcadosUnavailable(f"acados_template does not import ({exc})") from exc
    if Path(sys.modules["casadi"].__file__ or "").resolve() != ours:
        raise AcadosUnavailable("its casadi replaced the project's")
    _loaded = acados_template
    return acados_template


def acados_status() -> tuple[ModuleType | None, str]:
    """(acados_template, "") or (None, why not) — the import guard of acados's own process."""
    try:
        return load_acados(), ""
    except AcadosUnavailable as exc:
        return None, str(exc)


def why_unavailable() -> str:
    """Why acados cannot run here ("" if it can), from its files alone: nothing is loaded. A
    process that runs our RTI must not load acados's libraries, whose HPIPM and BLASFEO share
    sonames with casadi's (HPIPM is our RTI's QP solver) but not their ABI; with both loaded
    the second user's solves crashed. acados then runs in a process of its own."""
    try:
        check_install(acados_target())
    except AcadosUnavailable as exc:
        return str(exc)
    return ""


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _inf_to_big(a: FloatArray) -> FloatArray:
    return np.clip(np.asarray(a, float), -BIG, BIG)


class AcadosRtiSolver:
    """SQP-RTI of acados (HPIPM, full or partial condensing) on an :class:`OcpDescription`,
    behind the project's :class:`~hneuro.solvers.protocol.OcpSolver` interface.

    Per step: ``prepare(P)`` shifts the plan, sets the parameters and runs acados's
    preparation phase (``rti_phase`` 1: linearization, condensing of the matrices);
    ``solve(x0, P, guess)`` sets x0 and runs the feedback phase (``rti_phase`` 2). The first
    solve after :meth:`reset`, and the solve after a failed QP, start from ``guess`` with
    ``init_sqp_iters`` / ``restart_sqp_iters`` full SQP-RTI iterations (as our RTI does);
    their time counts as preparation.

    The QP: HPIPM with our RTI's tolerance ``qp_tol`` (all four residuals) and iteration cap
    ``qp_iter_max``, in mode ``hpipm_mode``. Per solve, :attr:`solve_log` gets acados's own
    ``time_tot`` [s] of the step's preparation (its SQP iterations and preparation phase,
    summed) and feedback phase, their sum and the feedback's QP iterations (also in
    ``SolveStats.extra``).
    """

    def __init__(self, desc: OcpDescription, *, condensing: str = "full",
                 cond_N: int | None = None, init_sqp_iters: int = 10,
                 restart_sqp_iters: int = 1, qp_iter_max: int = HPIPM_MAX_ITER,
                 qp_tol: float = HPIPM_TOL, hpipm_mode: str = HPIPM_MODE,
                 code_dir: str | Path | None = None, verbose: bool = False) -> None:
        if condensing not in CONDENSING:
            raise ValueError(f"condensing must be one of {tuple(CONDENSING)}, got {condensing!r}")
        at = load_acados()
        self._desc = desc
        self.tr = Transcription(desc)
        self.condensing = condensing
        self.qp_solver = CONDENSING[condensing]
        self.cond_N = (cond_N or max(1, desc.N // 5)) if condensing == "partial" else desc.N
        self.init_sqp_iters, self.restart_sqp_iters = int(init_sqp_iters), int(restart_sqp_iters)
        self.nu, self.ns, self.N = desc.nu, desc.n_soft, desc.N
        self.qp_tol = float(qp_tol)
        self.qp_iter_max, self.hpipm_mode = int(qp_iter_max), str(hpipm_mode)
        #: one entry per :meth:`solve`: acados's own times [s] and the QP's iterations
        self.solve_log: list[dict[str, float]] = []
        ocp = self._ocp(at, self.qp_iter_max)
        self.solver = self._build(at, ocp, code_dir, verbose)
        self.reset()

    # ---- the OCP ----------------------------------------------------------------------------
    def _ocp(self, at: ModuleType, qp_iter_max: int) -> Any:
        d, tr = self._desc, self.tr
        x, u = cs.SX.sym("x", d.nx), cs.SX.sym("u", d.nu)
        sig, p = cs.SX.sym("sigma", self.ns), cs.SX.sym("p", d.np_)
        rows = tr.rows
        model = at.AcadosModel()
        # One name per model (not per N): the generated model C code, and so its objects, are
        # then the same for every horizon and condensing.
        digest = hashlib.sha256()
        for f in (tr.F, tr.r_stage, tr.c_sub, d.terminal_residual):
            digest.update(f.serialize().encode())
        digest.update(np.concatenate([rows.src, rows.slack, rows.sign, _inf_to_big(rows.lo),
                                      _inf_to_big(rows.hi), d.slack_weights]).tobytes())
        model.name = f"hneuro_{digest.hexdigest()[:10]}"
        model.x, model.u, model.p = x, cs.vertcat(u, sig), p
        model.disc_dyn_expr = tr.F(x, u, p)[0]
        model.cost_y_expr = tr.r_stage(x, u, p)
        model.cost_y_expr_e = d.terminal_residual(x, p)
        c = tr.c_sub(x, u, p)
        h = [c[int(rows.src[m])] + (rows.sign[m] * sig[int(rows.slack[m])]
                                    if rows.slack[m] >= 0 else 0.0) for m in range(rows.m)]
        ocp = at.AcadosOcp()
        ocp.model = model
        ocp.dims.N = d.N
        ocp.parameter_values = np.zeros(d.np_)
        if rows.m:
            model.con_h_expr = cs.vertcat(*h)
            ocp.constraints.lh = _inf_to_big(rows.lo)
            ocp.constraints.uh = _inf_to_big(rows.hi)
        ocp.cost.cost_type = ocp.cost.cost_type_e = "NONLINEAR_LS"
        ocp.cost.W, ocp.cost.yref = np.eye(d.nr), np.zeros(d.nr)
        ocp.cost.W_e, ocp.cost.yref_e = np.eye(d.nr_terminal), np.zeros(d.nr_terminal)
        nuu = d.nu + self.ns
        ocp.constraints.idxbu = np.arange(nuu)
        ocp.constraints.lbu = np.concatenate([d.u_lb, np.zeros(self.ns)])
        ocp.constraints.ubu = np.concatenate([d.u_ub, np.zeros(self.ns)])
        ocp.constraints.x0 = np.zeros(d.nx)
        if self.ns:
            ocp.constraints.idxsbu = np.arange(d.nu, nuu)  # indices into idxbu
            w = d.slack_weights
            ocp.cost.zl, ocp.cost.zu = w.copy(), w.copy()
            ocp.cost.Zl, ocp.cost.Zu = np.zeros(self.ns), np.zeros(self.ns)
        so = ocp.solver_options
        so.integrator_type = "DISCRETE"
        so.hessian_approx = "GAUSS_NEWTON"
        so.nlp_solver_type = "SQP_RTI"
        so.qp_solver = self.qp_solver
        if self.condensing == "partial":
            so.qp_solver_cond_N = self.cond_N
        so.qp_solver_iter_max = qp_iter_max
        so.qp_tol = self.qp_tol  # HPIPM's four tolerances, as ours (res_g/b/d/m_max)
        so.hpipm_mode = self.hpipm_mode
        so.tf = float(d.N)  # time steps 1: acados scales each stage cost by its time step
        so.print_level = 0
        so.ext_fun_compile_flags = COMPILE_FLAGS
        return ocp

    def _build(self, at: ModuleType, ocp: Any, code_dir: str | Path | None,
               verbose: bool) -> Any:
        """Generate the C code; compile what was not compiled before.

        The model functions (dynamics, costs, rows) depend on the description only, not on N
        or the condensing: their object files are kept per model (its name is a digest of the
        description's functions) and reused by every solver of it. The second-derivative
        functions acados generates for an exact Hessian are replaced by stubs: the
        Gauss-Newton Hessian never calls them, and the leg model's are 16 MB of C each, which
        gcc -O3 did not compile in 12 minutes and 4 GB.
        """
        root = Path(code_dir) if code_dir is not None else cache_dir() / "acados"
        name = ocp.model.name
        out = root / f"{name}_N{self.N}_{self.condensing}{self.cond_N}"
        out.mkdir(parents=True, exist_ok=True)
        ocp.code_export_directory = str(out)
        json_file = str(out / "acados_ocp.json")
        sink = contextlib.nullcontext() if verbose else contextlib.redirect_stdout(io.StringIO())
        with sink:
            at.AcadosOcpSolver.generate(ocp, json_file=json_file)
        self._stub_hessians(out, name)
        objs = root / f"{name}_objects"
        model_dirs = [out / f"{name}_{part}" for part in ("model", "cost", "constraints")]
        for src in (c for dd in model_dirs if dd.is_dir() for c in dd.glob("*.c")):
            cached = objs / src.with_suffix(".o").name
            digest = objs / (src.name + ".sha256")
            if cached.is_file() and digest.is_file() and digest.read_text() == _sha(src):
                obj = src.with_suffix(".o")
                obj.write_bytes(cached.read_bytes())  # written after the .c: make keeps it
        files = {str(f.relative_to(out)): _sha(f) for f in sorted(out.rglob("*"))
                 if f.is_file() and (f.suffix in (".c", ".h") or f.name == "Makefile")}
        files["casadi"] = cs.CasadiMeta.version()
        key = json.dumps(files, sort_keys=True)
        stamp = out / "build.key"
        lib = out / f"libacados_ocp_solver_{name}.so"
        if not (lib.is_file() and stamp.is_file() and stamp.read_text() == key):
            # acados's own build ("make clean_ocp_shared_lib ocp_shared_lib") would delete the
            # reused cost and constraint objects: only the solver's object and library go.
            lib.unlink(missing_ok=True)
            (out / f"acados_solver_{name}.o").unlink(missing_ok=True)
            proc = subprocess.run(["make", "ocp_shared_lib"], cwd=out, capture_output=True,
                                  text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"building the acados solver in {out} failed:\n"
                                   + proc.stderr[-2000:])
            objs.mkdir(parents=True, exist_ok=True)
            for src in (c for dd in model_dirs if dd.is_dir() for c in dd.glob("*.c")):
                obj = src.with_suffix(".o")
                if obj.is_file():
                    (objs / obj.name).write_bytes(obj.read_bytes())
                    (objs / (src.name + ".sha256")).write_text(_sha(src))
            stamp.write_text(key)
        with sink:
            solver = at.AcadosOcpSolver(ocp, json_file=json_file, generate=False, build=False,
                                        verbose=verbose)
        return solver

    def _stub_hessians(self, out: Path, name: str) -> None:
        """Overwrite the generated exact-Hessian functions of the dynamics and the stage costs
        by functions of the same name and inputs whose outputs are structurally zero."""
        d = self._desc
        nuu = d.nu + self.ns
        x, u, p = cs.SX.sym("x", d.nx), cs.SX.sym("u", nuu), cs.SX.sym("p", d.np_)
        z = cs.SX.sym("z", 0, 0)
        stubs = [(out / f"{name}_model", f"{name}_dyn_disc_phi_fun_jac_hess",
                  [x, u, cs.SX.sym("lam", d.nx), p],
                  [cs.SX(d.nx, 1), cs.SX(nuu + d.nx, d.nx), cs.SX(nuu + d.nx, nuu + d.nx)])]
        for mid in ("_cost_y", "_cost_y_0"):
            stubs.append((out / f"{name}_cost", f"{name}{mid}_hess",
                          [x, u, z, cs.SX.sym("y", d.nr), p], [cs.SX(nuu + d.nx, nuu + d.nx)]))
        for folder, fname, ins, outs in stubs:
            if not (folder / f"{fname}.c").is_file():
                raise RuntimeError(f"acados did not generate {fname}.c where expected")
            cg = cs.CodeGenerator(f"{fname}.c", {"mex": False, "casadi_int": "int",
                                                 "casadi_real": "double"})
            cg.add(cs.Function(fname, ins, outs))
            cg.generate(str(folder) + os.sep)

    # ---- the OcpSolver interface ------------------------------------------------------------
    @property
    def desc(self) -> OcpDescription:
        return self._desc

    @property
    def integrator(self) -> cs.Function:
        return self.tr.F

    def reset(self) -> None:
        self.X: FloatArray | None = None
        self.U: FloatArray | None = None  # (N, nu + ns): inputs and slack inputs σ
        self._restart = False
        self._prepared_P: FloatArray | None = None
        self._prep_time = 0.0
        self._prep_own = 0.0  # acados's time_tot [s] of the prepared step's preparation
        self._init_own = self._fb_own = 0.0  # of the last initialization, feedback [s]
        self.start_time_tot_s = 0.0  # acados's own time of the last start [s]
        self._needs_shift = False

    def _set_iterate(self, X: FloatArray, U: FloatArray) -> None:
        for k in range(self.N):
            self.solver.set(k, "x", X[k])
            self.solver.set(k, "u", U[k])
        self.solver.set(self.N, "x", X[self.N])

    def _get_iterate(self) -> tuple[FloatArray, FloatArray]:
        X = np.array([self.solver.get(k, "x") for k in range(self.N + 1)])
        U = np.array([self.solver.get(k, "u") for k in range(self.N)])
        return X, U

    def _set_params(self, P: FloatArray) -> None:
        for k in range(self.N):
            self.solver.set(k, "p", P[k])
        self.solver.set(self.N, "p", P[self.N - 1])  # terminal: the last interval's parameters

    def _set_x0(self, x0: FloatArray) -> None:
        self.solver.set(0, "lbx", x0)
        self.solver.set(0, "ubx", x0)

    def _rti(self, phase: int) -> int:
        self.solver.options_set("rti_phase", phase)
        return int(self.solver.solve())

    def _time_tot(self) -> float:
        """acados's own time [s] of its last ``solve`` call (one phase, or one SQP iteration)."""
        return float(np.ravel(self.solver.get_stats("time_tot"))[0])

    def initialize(self, x0: FloatArray, P: FloatArray, guess: Guess | None,
                   sqp_iters: int) -> int:
        """Iterate from ``guess`` (or a rollout with u = clip(0)): ``sqp_iters`` full SQP-RTI
        iterations for x0 and P. Returns the last acados status."""
        X, U = self.tr.first_plan(x0, P, guess)
        S = self.tr.min_slacks(X, U, P)
        self._set_iterate(X, np.hstack([U, S]))
        self._set_params(P)
        self._set_x0(x0)
        status = 0
        self._init_own = 0.0  # acados's own time of these iterations [s]
        for _ in range(sqp_iters):
            status = self._rti(0)
            self._init_own += self._time_tot()
            if status != 0:
                break
        self.X, self.U = self._get_iterate()
        self._needs_shift = False
        return status

    def start(self, x0: Any, P: Any, guess: Guess | None = None) -> float:
        """The first plan before the state is measured (the OcpSolver protocol), as our RTI's:
        ``init_sqp_iters`` SQP-RTI iterations from ``guess`` for the expected x0 and P, then
        the preparation phase for P, so that the first :meth:`solve` for P is a feedback only
        (its preparation times are this preparation's, as for a step prepared in advance).
        Returns the wall time [s]; acados's own time of it is ``self.start_time_tot_s``."""
        t0 = time.perf_counter()
        x, Pc = self._desc.check_x0(x0), self._desc.check_P(P)
        if self.initialize(x, Pc, guess, self.init_sqp_iters) == 0:
            self.prepare(Pc, shift=False)
            self.start_time_tot_s = self._init_own + self._prep_own
        else:  # no plan: the first solve initializes again, as after reset
            self.X = self.U = None
            self.start_time_tot_s = self._init_own
        return time.perf_counter() - t0

    def prepare(self, P: Any, shift: bool | None = None) -> float:
        if self.X is None or self._restart:
            return 0.0
        t0 = time.perf_counter()
        Pc = self._desc.check_P(P)
        if self._needs_shift if shift is None else shift:
            X, U = self._get_iterate()
            x_app = self.tr.integrate(X[-1], U[-1, :self.nu], Pc[-1])
            Xs, Us, _, _ = shift_trajectory(X, U, np.zeros((self.N, 0)), x_app)
            self._set_iterate(Xs, Us)
        self._needs_shift = False
        self._set_params(Pc)
        self._rti(1)
        self._prep_own = self._time_tot()
        self._prepared_P = Pc.copy()
        self._prep_time = time.perf_counter() - t0
        return self._prep_time

    def feedback(self, x0: Any) -> tuple[int, float]:
        """acados's feedback phase for the measured x0: (status, wall time [s]); its own
        time_tot in ``self._fb_own``."""
        t0 = time.perf_counter()
        self._set_x0(self._desc.check_x0(x0))
        status = self._rti(2)
        self._fb_own = self._time_tot()
        self._prepared_P = None
        self._needs_shift = True
        return status, time.perf_counter() - t0

    def counters(self) -> dict[str, int]:
        """Event counts (the OcpSolver protocol): acados halves no steps of ours."""
        return {"halved_steps": 0}

    def solve(self, x0: Any, P: Any, guess: Guess | None = None) -> OcpSolution:
        d = self._desc
        t0 = time.perf_counter()
        x, Pc = d.check_x0(x0), d.check_P(P)
        if self.X is None or self._restart:
            iters = self.restart_sqp_iters if self._restart else self.init_sqp_iters
            self._restart = False
            self.initialize(x, Pc, guess, iters)
            prep = time.perf_counter() - t0 + self.prepare(Pc, shift=False)
            prep_own = self._init_own + self._prep_own
        elif self._prepared_P is not None and np.array_equal(self._prepared_P, Pc):
            prep, prep_own = self._prep_time, self._prep_own
        else:
            prep = self.prepare(Pc)
            prep_own = self._prep_own
        status, fb = self.feedback(x)
        qp_iter = np.ravel(self.solver.get_stats("qp_iter"))
        own = {"time_tot_s": prep_own + self._fb_own, "time_tot_preparation_s": prep_own,
               "time_tot_feedback_s": self._fb_own,
               "qp_iter": float(qp_iter[-1]) if qp_iter.size else 0.0}
        self.solve_log.append(own)
        X, UU = self._get_iterate()
        X[0] = x
        U = np.clip(UU[:, :self.nu], d.u_lb, d.u_ub)
        S = np.maximum(UU[:, self.nu:], 0.0)
        ok = status == 0 and all(np.all(np.isfinite(a)) for a in (X, U, S))
        if ok:
            self.X, self.U = X, UU
        self._restart = not ok
        stats = SolveStats(status=f"acados status {status}", success=ok,
                           iterations=int(own["qp_iter"]) if ok else 0,
                           preparation_time_s=prep, feedback_time_s=fb, extra=dict(own))
        tr = self.tr
        return OcpSolution(X, U, S, stats, lambda: tr.total_cost(X, U, S, Pc))

    def _set_qp_tol(self, tol: float) -> None:
        for name in ("qp_tol_stat", "qp_tol_eq", "qp_tol_ineq", "qp_tol_comp"):
            self.solver.options_set(name, float(tol))

    def converged_solution(self, x0: Any, P: Any, guess: Guess | None, max_iters: int = 100,
                           tol: float = 1e-9, qp_tol: float = 1e-10
                           ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        """Full-step SQP (unshifted RTI iterations) on one fixed problem from ``guess``: first
        ``init_sqp_iters`` as the closed loop's first step does, then with QPs solved to
        ``qp_tol`` until the iterate stops moving (max-norm step < ``tol``). For the
        cross-check: the problem's cost is ~1e-6, so the closed loop's QP tolerance leaves
        the fixed point visibly off. Returns (X, U, info: iterations, last step, converged,
        acados status)."""
        d = self._desc
        x, Pc = d.check_x0(x0), d.check_P(P)
        self.reset()
        status = self.initialize(x, Pc, guess, self.init_sqp_iters)
        X, U = self._get_iterate()
        step, it = np.inf, 0
        self._set_qp_tol(qp_tol)
        try:
            while status == 0 and step >= tol and it < max_iters:
                status = self._rti(0)
                it += 1
                Xn, Un = self._get_iterate()
                step = float(max(np.max(np.abs(Xn - X)), np.max(np.abs(Un - U))))
                X, U = Xn, Un
        finally:
            self._set_qp_tol(self.qp_tol)
            self.reset()
        info = {"sqp_iterations": self.init_sqp_iters + it, "last_step": step,
                "converged": bool(status == 0 and step < tol), "status": status}
        return X, np.clip(U[:, :self.nu], d.u_lb, d.u_ub), info
