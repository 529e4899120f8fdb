"""The paper's Section V experiment, and the sweeps that go beyond its single run.

- Fig. 1: toe paths of every safety form against the obstacle (disturbed).
- Fig. 2: μ_pf, μ_df with and without the fatigue ZCBFs (robust clearance ZCBF on in both), for
  the default subject and for a documented fatigue-prone subject (``fatigue_prone.toml``): at the
  default subject's literature fatigue rates one swing moves μ by about 0.002, so whether μ
  crosses μ₀ = 0.698 depends on the subject, and we show both.
- Sweeps: min clearance against γ (every form) and against the disturbance amplitude (the
  paper's three forms), per safety form.

Every run is a folder (summary.json, trajectory.csv, …); ``results.md`` tabulates them. One
:class:`~hneuro.sim.closedloop.ClosedLoop` per subject is built once and reused for all its
variants.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hneuro.io.atomic import write_text_atomic
from hneuro.io.bundled import subject_path
from hneuro.io.names import PAPER_FORMS, SAFETY_FORMS
from hneuro.io.scenario import Scenario, load_scenario, override
from hneuro.io.subject import Subject, load_subject
from hneuro.sim.closedloop import ClosedLoop, RunResult

GAMMAS = (30.0, 100.0, 300.0, 1000.0, 1500.0, 3000.0)
CAMPAIGN_SEEDS = tuple(range(5))
CAMPAIGN_SCALE = 4.0  # the largest scale at which every form still cleared at the paper's phase
DISTURBANCE_SCALES = (0.0, 1.0, 4.0, 16.0, 32.0)
PAPER_ACCEL_FRACTION = 0.15  # Section V: "15 % of the maximum expected angular acceleration"


@dataclass
class PaperResults:
    """Run summaries by name, plus the sweep tables (x values and min clearance per form)."""

    out_dir: Path
    runs: dict[str, dict] = field(default_factory=dict)
    gamma_sweep: dict[str, list[float]] = field(default_factory=dict)
    disturbance_sweep: dict[str, list[float]] = field(default_factory=dict)
    gammas: tuple[float, ...] = GAMMAS
    scales: tuple[float, ...] = DISTURBANCE_SCALES
    groups: dict[str, list[str]] = field(default_factory=dict)
    campaign: dict[str, list[float]] = field(default_factory=dict)  # form -> min clearances
    campaign_scale: float = CAMPAIGN_SCALE


def _save(results: PaperResults, name: str, result: RunResult, group: str) -> None:
    result.save(results.out_dir / "runs" / name)
    results.runs[name] = result.summary
    results.groups.setdefault(group, []).append(name)


@dataclass
class _Paper:
    """One run of the experiment: where it writes, on which scenario, how it reports."""

    res: PaperResults
    scenario: Scenario
    progress: bool | None
    log: Callable[[str], object]

    def swing(self, on: ClosedLoop, settings: dict, sc: Scenario | None = None) -> RunResult:
        """One swing of ``sc`` (default: the experiment's scenario) with ``settings`` (dotted
        scenario keys) on a built loop."""
        on.configure(override(sc or self.scenario, settings))
        return on.run(progress=self.progress)

    def keep(self, name: str, r: RunResult, group: str) -> None:
        _save(self.res, name, r, group)
        self.log(_line(name, r.summary))

    def every_form(self, on: ClosedLoop, name: str, group: str, forms=PAPER_FORMS,
                   sc: Scenario | None = None, **settings) -> None:
        for form in forms:
            r = self.swing(on, {"controller.safety": form, "controller.fatigue_cbf": True,
                                **settings}, sc)
            self.keep(f"{name}_{form}", r, group)

    def sweep(self, on: ClosedLoop, form: str, key: str, values, name: str, group: str,
              also=lambda v: {}) -> list[float]:
        """Min clearances [m] of ``form`` over ``values`` of the scenario ``key`` (and the
        settings ``also(value)``), each run kept as ``name.format(form=…, v=…)``."""
        out = []
        for v in values:
            r = self.swing(on, {"controller.safety": form, "controller.fatigue_cbf": True,
                                key: v, **also(v)})
            self.keep(name.format(form=form, v=v), r, group)
            out.append(r.summary["min_clearance_m"])
        return out

    def phase_campaign(self, on: ClosedLoop, form: str, seeds) -> list[float]:
        """Min clearances [m] of ``form`` at random disturbance phases (one run per seed)."""
        out = []
        for seed in seeds:
            r = self.swing(on, {"controller.safety": form, "controller.fatigue_cbf": True,
                                "disturbance.seed": seed, "disturbance.random_phase": True,
                                "disturbance.scale": CAMPAIGN_SCALE})
            out.append(r.summary["min_clearance_m"])
        self.log(f"  campaign {form:<10} x{CAMPAIGN_SCALE:g}, {len(out)} phases: "
                 f"{sum(x < 0 for x in out)} collided, worst {1e3 * min(out):+.2f} mm")
        return out


def run_paper(out_dir: str | Path, *, subject: Subject | None = None,
              fatigue_subject: Subject | None = None, scenario: Scenario | None = None,
              solver: str = "ipopt", quick: bool = False, progress: bool | None = None,
              log=print) -> PaperResults:
    """Run every variant; write run folders, ``results.json`` and ``results.md``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    subject = subject or load_subject(subject_path("example"))
    fatigue_subject = fatigue_subject or load_subject(subject_path("fatigue_prone"))
    scenario = override(scenario or load_scenario("paper"), {"controller.solver": solver})
    gammas = (300.0, 1500.0) if quick else GAMMAS
    scales = (1.0, 16.0) if quick else DISTURBANCE_SCALES
    res = PaperResults(out, gammas=gammas, scales=scales)
    paper = _Paper(res, scenario, progress, log)
    log(f"building the controller for {subject.name} ({solver}) …")
    loop = ClosedLoop(subject, scenario)

    paper.every_form(loop, "fig1", "fig1", forms=SAFETY_FORMS)
    r = paper.swing(loop, {"controller.safety": "robust", "controller.fatigue_cbf": False})
    paper.keep(f"fig2_{subject.name}_no_fatigue_cbf", r, f"fig2_{subject.name}")
    res.groups[f"fig2_{subject.name}"].insert(0, "fig1_robust")
    # The paper reads its 48.3 °/s² as 15 % of the largest expected angular acceleration; on
    # this swing the same number is ~1.5 % of the peak |q̈_d|. Fig. 1 at the paper's reading:
    paper.every_form(loop, "relative", "paper_relative_disturbance",
                     **{"disturbance.accel_fraction": PAPER_ACCEL_FRACTION})
    # Fig. 1 in the idealized loop (a and μ measured) beside the realistic one above.
    ideal = override(scenario, {"sensing.full_state": True})
    if not scenario.sensing.full_state:
        log(f"building the idealized loop for {subject.name} (a and μ measured) …")
        paper.every_form(ClosedLoop(subject, ideal), "ideal", "idealized_loop", sc=ideal)

    for form in SAFETY_FORMS:  # euclidean's h ≥ 0 has no γ: one run stands for the row
        values = gammas[:1] if form == "euclidean" else gammas
        res.gamma_sweep[form] = paper.sweep(loop, form, "controller.gamma_obstacle", values,
                                            "gamma_{form}_{v:g}", "gamma_sweep")
        res.gamma_sweep[form] *= len(gammas) // len(values)
    for form in PAPER_FORMS:
        res.disturbance_sweep[form] = paper.sweep(
            loop, form, "disturbance.scale", scales, "disturbance_{form}_x{v:g}",
            "disturbance_sweep", also=lambda x: {"disturbance.enabled": x > 0})
    # The sweep above uses the paper's one phase; the outcome depends on where the sinusoid
    # stands when the toe passes the obstacle. Random phases (seeded) per channel:
    for form in PAPER_FORMS:
        res.campaign[form] = paper.phase_campaign(
            loop, form, CAMPAIGN_SEEDS[:2] if quick else CAMPAIGN_SEEDS)

    log(f"building the controller for {fatigue_subject.name} …")
    fig2 = [(scenario, "", f"fig2_{fatigue_subject.name}")]
    if not scenario.sensing.full_state:  # where estimating μ matters most: a tiring muscle
        fig2.append((ideal, "ideal_", "idealized_loop"))
    for sc, prefix, group in fig2:
        floop = ClosedLoop(fatigue_subject, sc)
        for on in (True, False):
            r = paper.swing(floop, {"controller.safety": "robust", "controller.fatigue_cbf": on},
                            sc)
            paper.keep(f"{prefix}fig2_{fatigue_subject.name}_"
                       f"{'fatigue_cbf' if on else 'no_fatigue_cbf'}", r, group)

    write_text_atomic(out / "results.json", json.dumps({
        "runs": res.runs, "gamma_sweep": {"gamma": list(gammas), **res.gamma_sweep},
        "disturbance_sweep": {"scale": list(scales), **res.disturbance_sweep},
        "phase_campaign": {"scale": CAMPAIGN_SCALE, **res.campaign},
        "groups": res.groups}, indent=2) + "\n")
    write_text_atomic(out / "results.md", results_markdown(res))
    return res


def _line(name: str, s: dict) -> str:
    return (f"  {name:<38} collided={str(s['collided']):<5} clearance="
            f"{1e3 * s['min_clearance_m']:+7.2f} mm reached={str(s['reached_target']):<5} "
            f"min μ_df={s['min_mu']['df']:.5f} solve={1e3 * s['solve_time_s']['median']:6.1f} ms "
            f"failures={s['solver_failures']}")


def load_results(path: str | Path) -> PaperResults:
    """The :class:`PaperResults` of a ``results.json`` (``run_paper``'s table of every swing),
    for regenerating ``results.md`` from it alone."""
    path = Path(path)
    d = json.loads(path.read_text())
    gamma, scale, phase = (dict(d[k]) for k in ("gamma_sweep", "disturbance_sweep",
                                                 "phase_campaign"))
    return PaperResults(path.parent, runs=d["runs"], gammas=tuple(gamma.pop("gamma")),
                        scales=tuple(scale.pop("scale")), campaign_scale=phase.pop("scale"),
                        gamma_sweep=gamma, disturbance_sweep=scale, campaign=phase,
                        groups=d["groups"])


def results_markdown(res: PaperResults) -> str:
    """The results table, one row per run, grouped by figure."""
    lines = ["# Paper experiment (Section V) and sweeps", "",
             "Generated from results.json (`hneuro paper`; `hneuro report` regenerates it); do "
             "not edit.", "",
             "One row per closed-loop swing. Clearance is the minimum over 1 ms plant samples of",
             "‖z_toe − z_c‖ − R; negative means the toe entered the obstacle disc.", ""]
    first = next(iter(res.runs.values()), None)
    if first is not None and "horizon" in first:
        lines += [f"Solver {first['solver']}, N = {first['horizon']}, Δt = {first['dt_s']} s, "
                  f"γ = {first['gamma']['obstacle']:g} unless swept, μ₀ = {first['mu0']['df']}, "
                  f"the paper's disturbance unless swept (γ sweep: {list(res.gammas)}; "
                  f"disturbance scales: {list(res.scales)}).", ""]
        if "accel_fraction" in first:
            lines += [f"The disturbance: {first['accel_amplitude_deg_s2']:.1f} °/s² is "
                      f"{100 * first['accel_fraction']:.2f} % of this swing's peak |q̈_d| "
                      f"({first['accel_amplitude_deg_s2'] / first['accel_fraction']:.0f} °/s²); "
                      f"the paper's reading, {100 * PAPER_ACCEL_FRACTION:g} % of the peak, is the "
                      "group paper_relative_disturbance.", ""]
        if "full_state" in first:
            lines += ["The loop: " + ("the controller measures the full state (idealized)."
                                      if first["full_state"] else
                                      "the controller measures q and q̇ and estimates a and μ "
                                      "from the inputs it sent (the realistic default); the "
                                      "group idealized_loop repeats Fig. 1 and the "
                                      "fatigue-prone Fig. 2 with a and μ measured."), ""]
    head = ("| run | safety | fatigue ZCBF | collided | min clearance [mm] | reached | "
            "min μ_pf | min μ_df | solve median [ms] | solve p95 [ms] | iters median | "
            "failures |")
    for group, names in res.groups.items():
        lines += [f"## {group}", "", head, "|" + "---|" * 12]
        for n in names:
            s = res.runs[n]
            lines.append(
                f"| {n} | {s['safety']} | {'on' if s['fatigue_cbf'] else 'off'} | "
                f"{'**yes**' if s['collided'] else 'no'} | {1e3 * s['min_clearance_m']:+.2f} | "
                f"{'yes' if s['reached_target'] else 'no'} | {s['min_mu']['pf']:.5f} | "
                f"{s['min_mu']['df']:.5f} | {1e3 * s['solve_time_s']['median']:.1f} | "
                f"{1e3 * s['solve_time_s']['p95']:.1f} | {s['iterations']['median']:.0f} | "
                f"{s['solver_failures']} |")
        lines.append("")
    if res.campaign:
        lines += [f"## phase campaign (disturbance × {res.campaign_scale:g}, random phases, "
                  "seeds 0…)", "", "| safety | runs | collided | median clearance [mm] | "
                  "worst clearance [mm] |", "|---|---|---|---|---|"]
        for form, c in res.campaign.items():
            arr = np.asarray(c)
            lines.append(f"| {form} | {arr.size} | {int(np.sum(arr < 0))} | "
                         f"{1e3 * np.median(arr):+.2f} | {1e3 * arr.min():+.2f} |")
        lines.append("")
    return "\n".join(lines)
