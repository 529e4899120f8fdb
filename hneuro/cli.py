"""The ``hneuro`` command line. Bad input: one line on stderr naming file, key and problem,
exit status 2, no traceback."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hneuro.io.atomic import write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.names import SAFETY_FORMS, SOLVERS


def _cmd_urdf(args) -> int:
    from hneuro.io.subject import load_subject
    from hneuro.model.urdfgen import subject_urdf

    subject = load_subject(args.subject)
    text = subject_urdf(subject)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, text)
    print(f"wrote {out} ({subject.name})")
    return 0


def _cmd_info(args) -> int:
    from hneuro.io.subject import load_subject
    from hneuro.model.leg import Leg

    subject = load_subject(args.subject)
    leg = Leg.from_subject(subject)
    print(leg.summary())
    print(f"  symbolic twin: {leg.casadi_backend}")
    return 0


def _parse_value(text: str):
    """A ``--set`` value as TOML reads it (30, 1.5, true, "robust", [0.1, 0.2]); a bare word is
    a string."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _scenario(args, *, seed: bool = True):
    """The scenario of ``--scenario`` with the command line's settings: ``--set KEY=VALUE``
    and the shorthands ``--safety``, ``--solver``, ``--no-fatigue-cbf``, ``--no-disturbance``
    and (``seed``) ``--seed``, all through :func:`hneuro.io.scenario.override`."""
    from hneuro.io.scenario import load_scenario, override

    settings, flag = {}, {}  # key → value; key → the option that set it (for errors)
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(None, "--set", f"must be KEY=VALUE, got {item!r}")
        settings[key.strip()] = _parse_value(value.strip())
    shorthands = [("--safety", args.safety, {"controller.safety": args.safety}),
                  ("--solver", args.solver, {"controller.solver": args.solver}),
                  ("--no-fatigue-cbf", args.no_fatigue_cbf, {"controller.fatigue_cbf": False}),
                  ("--no-disturbance", args.no_disturbance, {"disturbance.enabled": False}),
                  ("--seed", seed and args.seed is not None,
                   {"disturbance.seed": args.seed, "disturbance.random_phase": True})]
    for option, given, keys in shorthands:
        if given:
            settings |= keys
            flag |= dict.fromkeys(keys, option)
    scenario = load_scenario(args.scenario)
    try:
        return override(scenario, settings, source="command line", key_prefix="--set ")
    except ConfigError as exc:
        key = (exc.key or "").removeprefix("--set ")
        if key in flag:  # name the option the user typed, not the key it sets
            raise ConfigError(None, flag[key], exc.problem) from None
        raise


def _cmd_run(args) -> int:
    from hneuro.io.subject import load_subject
    from hneuro.sim.closedloop import ClosedLoop

    subject = load_subject(args.subject)
    scenario = _scenario(args)
    plant = load_subject(args.plant_subject) if args.plant_subject else None
    loop = ClosedLoop(subject, scenario, plant_subject=plant)
    on_step = None
    if args.view:
        from hneuro.viz.live import LiveView  # viz depends on hneuro, never the other way round

        view = LiveView(loop)
        print(f"meshcat: {view.url}", flush=True)
        on_step = view.update
    result = loop.run(on_step=on_step)
    out = result.save(args.out)
    s = result.summary
    if s["status"] != "ok":
        print(f"hneuro: error: {s['error']}; the partial trajectory is in {out}",
              file=sys.stderr)
        return 1
    on = "" if s["plant_subject"] == subject.name else f" on {s['plant_subject']}"
    print(f"{subject.name}{on} {s['safety']}/{s['solver']}: collided={s['collided']} "
          f"min_clearance={1000 * s['min_clearance_m']:+.1f} mm reached={s['reached_target']} "
          f"final_error={1000 * s['final_error_m']:.1f} mm min_mu_df={s['min_mu']['df']:.5f} "
          f"solve median={1000 * s['solve_time_s']['median']:.1f} ms "
          f"failures={s['solver_failures']} -> {out}")
    return 0


def _cmd_walk(args) -> int:
    from hneuro.io.session import Session, load_session
    from hneuro.io.subject import load_subject
    from hneuro.sim.walk import Walk

    subject = load_subject(args.subject)
    scenario = _scenario(args, seed=False)  # each swing draws its phases from (seed, step)
    session = (load_session(args.session, steps=args.steps) if args.session
               else Session.default(args.steps))
    plant = load_subject(args.plant_subject) if args.plant_subject else None
    w = Walk(subject, scenario, session, plant_subject=plant)
    result = w.run(seed=args.seed)
    out = result.save(args.out)
    s = result.summary
    below = ", ".join(f"{m} at step {k}" for m, k in s.first_step_below_mu0.items()
                      if k is not None) or "never"
    print(f"{s.subject} {s.safety}/{s.solver}: {s.steps_walked}/{s.steps} steps, "
          f"{s.collisions} collided, {s.reached} reached; min mu_df={s.min_mu['df']:.5f} "
          f"(mu0 {s.mu0['df']:g}), below mu0: {below}; {s.simulated_time_s:.1f} s walked in "
          f"{s.wall_time_s:.1f} s -> {out}")
    return 0 if s.steps_walked == s.steps else 1


def _cmd_paper(args) -> int:
    from hneuro.studies.paper import run_paper
    from hneuro.viz.paper_figures import (
        paper_figures,  # the CLI is the composition root of hneuro and viz
    )

    results = run_paper(args.out, solver=args.solver, quick=args.quick)
    for path in paper_figures(results):
        print(f"wrote {path}")
    print(f"wrote {Path(args.out) / 'results.md'}")
    return 0


def _cmd_campaign(args) -> int:
    from hneuro.campaign.report import write_report
    from hneuro.campaign.runner import run_campaign
    from hneuro.campaign.spec import load_campaign
    from hneuro.campaign.table import read_trials
    from hneuro.io.bundled import resolve_campaign
    from hneuro.viz.campaign_figures import campaign_figures

    spec = load_campaign(resolve_campaign(args.spec))
    if args.workers is not None and args.scheduler:
        raise ConfigError(None, "--workers", "give --workers or --scheduler, not both")
    done = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume)
    rows = read_trials(Path(args.out) / "trials.csv")
    report = write_report(args.out, rows)
    figures = campaign_figures(rows, [v.name for v in spec.variants], args.out)
    print(f"{done.ran} trial(s) run ({done.errors} recorded as errors, {done.retried} retried), "
          f"{done.skipped} already done, in {done.wall_time_s:.1f} s on {done.workers} "
          f"worker(s)")
    for path in [Path(args.out) / "trials.csv", report, *figures]:
        print(f"wrote {path}")
    return 0


def _cmd_report(args) -> int:
    from hneuro.campaign.report import regenerate

    folder = Path(args.folder)
    if (folder / "results.json").is_file():  # the paper's experiment
        from hneuro.io.atomic import write_text_atomic
        from hneuro.studies.paper import load_results, results_markdown

        text = results_markdown(load_results(folder / "results.json"))
        print(f"wrote {write_text_atomic(args.out or folder / 'report.md', text)}")
        return 0
    print(f"wrote {regenerate(folder, args.out)}")
    return 0


def _cmd_view(args) -> int:
    from hneuro.io.sessionfolder import is_session, read_session
    from hneuro.viz.rundata import load_run
    from hneuro.viz.scene import replay, replay_session

    if is_session(args.run_dir):  # a session folder (hneuro walk): all its swings in turn
        shown = replay_session(read_session(args.run_dir), html_path=args.html,
                               open_server=args.html is None)
    else:
        shown = replay(load_run(args.run_dir), html_path=args.html,
                       open_server=args.html is None)
    if args.html:
        print(f"wrote {args.html} (self-contained, opens offline)")
    else:
        print(f"meshcat: {shown.url}  (Ctrl-C to stop)")
        try:
            import time

            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0


def _cmd_plot(args) -> int:
    from hneuro.io.sessionfolder import is_session, read_session
    from hneuro.viz.plots import plot_run
    from hneuro.viz.rundata import load_run
    from hneuro.viz.session_figures import plot_session

    if is_session(args.run_dir):  # a session folder (hneuro walk): the session's figures
        paths = plot_session(read_session(args.run_dir), args.out or args.run_dir)
    else:
        paths = plot_run(load_run(args.run_dir), args.out or args.run_dir)
    for path in paths:
        print(f"wrote {path}")
    return 0


def _cmd_schema(args) -> int:
    from hneuro.io.settings import SCHEMAS, markdown_block, text_table

    names = [args.kind] if args.kind else list(SCHEMAS)
    for i, name in enumerate(names):
        if i:
            print()
        if args.markdown:  # the README's tables, marker comments included
            print(markdown_block(SCHEMAS[name]))
        else:
            if len(names) > 1:
                print(f"# {SCHEMAS[name].title}")
            print(text_table(SCHEMAS[name]))
    return 0


def _cmd_bench(args) -> int:
    import json

    from hneuro.io.atomic import write_text_atomic
    from hneuro.studies.bench import bench_report, run_bench, update_docs_speed

    if args.report_only:  # regenerate report.md (and --docs) from OUT/bench.json, run nothing
        source = args.out / "bench.json"
        write_text_atomic(args.out / "report.md", bench_report(json.loads(source.read_text())))
        print(f"wrote {args.out / 'report.md'}")
    else:
        horizons = tuple(int(n) for n in args.horizons.split(","))
        run_bench(args.out, horizons=horizons, peer=not args.no_peer)
    if args.docs is not None:
        changed = update_docs_speed(args.docs, args.out / "bench.json")
        print(f"{'updated' if changed else 'unchanged'}: {args.docs}")
    return 0


def _cmd_examples(args) -> int:
    from hneuro.io.bundled import bundled

    found = bundled()
    name_w = max((len(b.name) for b in found), default=0)
    path_w = max((len(str(b.path)) for b in found), default=0)
    for b in found:  # one line each, so the list greps
        print(f"{b.kind:<8} {b.name:<{name_w}}  {str(b.path):<{path_w}}  {b.description}")
    return 0


# A subject is resolved (and a bad one reported in one line) by load_subject, not by argparse.
_SUBJECT_HELP = "subject TOML file, or the name of a bundled one (hneuro examples)"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _loop_arguments(p: argparse.ArgumentParser, *, solver: str, seed_help: str) -> None:
    """The arguments of a closed loop, shared by ``run`` and ``walk``."""
    p.add_argument("subject", help=_SUBJECT_HELP)
    p.add_argument("--scenario", default=None,
                   help="scenario TOML file or bundled name: each swing's controller, "
                        "disturbance, fatigue floors")
    p.add_argument("--plant-subject", default=None, metavar="PERSON",
                   help="the person the plant simulates (a subject file or bundled name; "
                        "default SUBJECT, the controller's model); a scenario [mismatch] "
                        "applies to it")
    p.add_argument("--safety", choices=SAFETY_FORMS, default=None,
                   help="safety form (default: the scenario's [controller] safety)")
    p.add_argument("--no-fatigue-cbf", action="store_true", help="drop the fatigue ZCBFs")
    p.add_argument("--solver", choices=SOLVERS, default=solver,
                   help="ipopt: each step's NLP solved to convergence; rti: one SQP iteration "
                        "on HPIPM per step, real time (default: "
                        f"{solver or 'the scenario' + chr(39) + 's [controller] solver'})")
    p.add_argument("--no-disturbance", action="store_true",
                   help="switch the scenario's disturbance off")
    p.add_argument("--seed", type=int, default=None, help=seed_help)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set any scenario key (hneuro schema scenario), e.g. --set "
                        "controller.gamma_obstacle=30; repeatable")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hneuro", description="Robust MPC with zeroing CBFs for a hybrid neuroprosthesis.")
    sub = parser.add_subparsers(dest="command", required=True)
    _file_commands(sub)
    _loop_commands(sub)
    _study_commands(sub)
    _output_commands(sub)
    return parser


def _file_commands(sub) -> None:
    """The commands about files: a subject's URDF and model, the examples, the schema."""
    p = sub.add_parser("urdf", help="write a subject's URDF")
    p.add_argument("subject", help=_SUBJECT_HELP)
    p.add_argument("-o", "--output", required=True, help="output URDF path")
    p.set_defaults(func=_cmd_urdf, output_path=("--output", "output", False))

    p = sub.add_parser("info", help="print a subject's model summary")
    p.add_argument("subject", nargs="?", default="example", help=_SUBJECT_HELP)
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("examples", help="list the bundled subjects and campaign specs")
    p.set_defaults(func=_cmd_examples)

    p = sub.add_parser("schema", help="every configuration key: type, unit, default, range")
    p.add_argument("kind", nargs="?", choices=("subject", "scenario", "campaign", "session"),
                   help="one kind of file (default: all four)")
    p.add_argument("--markdown", action="store_true", help="as the README's tables")
    p.set_defaults(func=_cmd_schema)


def _loop_commands(sub) -> None:
    """The commands that run the closed loop: one swing, a walking session."""
    p = sub.add_parser("run", help="one closed-loop swing; writes summary.json, trajectory.csv")
    _loop_arguments(p, solver=None, seed_help="draw random disturbance phases from this seed")
    p.add_argument("--view", action="store_true", help="stream the run to meshcat")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=_cmd_run, output_path=("--out", "out", True))

    p = sub.add_parser("walk", help="a session of many swings, fatigue carried over: "
                                    "steps.csv, session.json, a run folder per swing")
    _loop_arguments(p, solver="rti", seed_help="swing k draws random disturbance phases from "
                                               "(SEED, k)")
    p.add_argument("--session", default=None,
                   help="session TOML file or bundled name (default: 20 steps over the "
                        "scenario's obstacle)")
    p.add_argument("--steps", type=_positive_int, default=None,
                   help="swings to walk (default: the session's walk.steps)")
    p.add_argument("--out", type=Path, required=True, help="session folder")
    p.set_defaults(func=_cmd_walk, output_path=("--out", "out", True))



def _study_commands(sub) -> None:
    """The paper's experiment, the bench, campaigns and their reports."""
    p = sub.add_parser("paper", help="the paper's Section V experiment, figures and sweeps")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--solver", choices=SOLVERS, default="ipopt")
    p.add_argument("--quick", action="store_true", help="two points per sweep instead of six")
    p.set_defaults(func=_cmd_paper, output_path=("--out", "out", True))

    p = sub.add_parser("bench", help="per-step cost of Ipopt, RTI and the acados and do-mpc peers")
    p.add_argument("--out", type=Path, default=Path("out/bench"))
    p.add_argument("--horizons", default="10,20,40,80",  # hneuro.studies.bench.HORIZONS
                   help="comma-separated N values")
    p.add_argument("--no-peer", action="store_true", help="skip the peers (acados, do-mpc)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write OUT/report.md from OUT/bench.json")
    p.add_argument("--docs", type=Path, default=None, metavar="MD",
                   help="also regenerate this file's generated block from OUT/bench.json "
                   "(docs/speed.md, with --out experiments/bench)")
    p.set_defaults(func=_cmd_bench, output_path=("--out", "out", True))

    p = sub.add_parser("campaign", help="many disturbed swings on Dask: trials.csv, report.md")
    p.add_argument("spec", help="campaign TOML file, or the name of a bundled one")
    p.add_argument("--out", type=Path, required=True, help="campaign folder")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="local Dask worker processes (default: one per CPU)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign in --out, skipping its finished trials")
    p.set_defaults(func=_cmd_campaign, output_path=("--out", "out", True))

    p = sub.add_parser("report", help="regenerate a campaign's or the paper experiment's "
                                      "report.md from its committed table alone")
    p.add_argument("folder", type=Path, help="campaign folder (trials.csv or trials.csv.gz) or "
                                             "paper folder (results.json)")
    p.add_argument("--out", type=Path, default=None, help="report file (default FOLDER/report.md)")
    p.set_defaults(func=_cmd_report, output_path=("--out", "out", False))



def _output_commands(sub) -> None:
    """The commands that show a finished run or session."""
    p = sub.add_parser("view", help="replay a run or session folder in meshcat, or export one "
                                    "HTML file")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--html", type=Path, default=None, help="write a self-contained HTML file")
    p.set_defaults(func=_cmd_view, output_path=("--html", "html", False))

    p = sub.add_parser("plot", help="write a run or session folder's figures (PNG)")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", type=Path, default=None, help="folder for the PNGs (default: run)")
    p.set_defaults(func=_cmd_plot, output_path=("--out", "out", True))


def _check_output(args) -> None:
    """Refuse, before any work, an output path that cannot be what the command writes (its
    ``output_path`` default: option, attribute, a folder?): a folder where a file already
    stands (or the other way round), or a path below a file."""
    if not hasattr(args, "output_path"):
        return
    option, attr, folder = args.output_path
    value = getattr(args, attr)
    if value is None:
        return
    path = Path(value)
    if folder and path.exists() and not path.is_dir():
        raise ConfigError(None, option, f"{path} is a file; the output is a folder")
    if not folder and path.is_dir():
        raise ConfigError(None, option, f"{path} is a folder; the output is a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(None, option, f"{parent} is a file, so {path} cannot be made")
            break


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _check_output(args)
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"hneuro: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `hneuro schema | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a process killed by it
    except OSError as exc:  # an output folder that cannot be written, a file that vanished
        where = exc.filename or "<output>"
        print(f"hneuro: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hneuro: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
