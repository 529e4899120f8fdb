"""The ``hneuro`` command line. Bad input: one line on stderr naming file, key and problem,
exit status 2, no traceback."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hneuro.io.atomic import write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.names import SAFETY_FORMS, SOLVERS
from hneuro.io.settings import SCENARIO, SCHEMAS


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


def _say_building(name: str, scenario) -> None:
    """One line before the few seconds of building the controller (graphs, solver)."""
    from hneuro.io.names import clinical_label

    c = scenario.controller
    print(f"building the controller for {name}: {clinical_label(c.safety)}, "
          f"{clinical_label(c.solver)} …", flush=True)


def _cmd_run(args) -> int:
    from hneuro.io.subject import load_subject
    from hneuro.sim.closedloop import ClosedLoop

    subject = load_subject(args.subject)
    scenario = _scenario(args)
    plant = load_subject(args.plant_subject) if args.plant_subject else None
    _say_building(subject.name, scenario)
    loop = ClosedLoop(subject, scenario, plant_subject=plant)
    on_step = None
    if args.view:
        from hneuro.viz.live import LiveView  # viz depends on hneuro, never the other way round

        view = LiveView(loop)
        print(f"meshcat: {view.url}", flush=True)
        on_step = view.update
    print(f"simulating the swing ({scenario.time_limit:g} s at most) …", flush=True)
    result = loop.run(on_step=on_step)
    out = result.save(args.out)
    s = result.summary
    from hneuro.viz.plots import plot_run
    from hneuro.viz.rundata import load_run
    from hneuro.viz.summary import run_summary_text

    # a few seconds of matplotlib after the swing: say so, or the command looks hung; a
    # diverged swing gets its figures too, they show where it went wrong
    print("writing figures and report.html …", flush=True)
    plot_run(load_run(out), out)
    print(run_summary_text(s, folder=out))
    if s["status"] != "ok":
        print(f"hneuro: error: {s['error']}; the partial trajectory is in {out}",
              file=sys.stderr)
        return 1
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
    _say_building(subject.name, scenario)
    w = Walk(subject, scenario, session, plant_subject=plant)
    print(f"walking {session.steps} swings (a progress bar on a terminal) …", flush=True)
    result = w.run(seed=args.seed)
    out = result.save(args.out)
    s = result.summary
    from hneuro.io.sessionfolder import read_session
    from hneuro.viz.session_figures import plot_session
    from hneuro.viz.summary import session_summary_text

    print("writing figures and report.html …", flush=True)  # seconds: not a hang
    session = read_session(out)  # the figures and the summary read what was written
    plot_session(session, out)
    print(session_summary_text(session.summary, session.steps, folder=out))
    return 0 if s.steps_walked == s.steps else 1


def _cmd_calibrate(args) -> int:
    from hneuro.io.protocol import load_protocol
    from hneuro.io.recording import CSV_FILE, JSON_FILE, write_recording
    from hneuro.io.subject import load_subject
    from hneuro.sim.calibration import calibrate

    subject = load_subject(args.subject)
    person = load_subject(args.plant_subject) if args.plant_subject else None
    scenario = _scenario(args, seed=False)
    protocol = load_protocol(args.protocol or "default")
    print(f"calibrating {person.name if person else subject.name} with the protocol "
          f"{protocol.name!r} ({protocol.duration_s:g} s; a progress bar on a terminal) …",
          flush=True)
    recording = calibrate(subject, person, scenario, protocol, seed=args.seed)
    out = write_recording(args.out, recording)
    print(f"recorded {len(recording.t)} samples ({recording.duration_s:.1f} s at "
          f"{recording.rate_hz:g} Hz) in {len(recording.blocks)} blocks")
    stop = recording.meta["safety"]["stimulation_stopped"]
    if stop is not None:
        print(f"stimulation stopped at t = {stop['t_s']:.2f} s in the {stop['block']} block: the "
              f"{stop['joint']} came within the protocol's margin of its range")
    for name in (CSV_FILE, JSON_FILE):
        print(f"wrote {out / name}")
    return 0


def _cmd_identify(args) -> int:
    from hneuro.identification import identification_text, identify, write_identification
    from hneuro.io.recording import read_recording
    from hneuro.io.subject import load_subject

    subject = load_subject(args.subject)
    recording = read_recording(args.recording)
    print(f"identifying {subject.name} from {args.recording} ({recording.duration_s:.0f} s "
          f"recorded) …", flush=True)
    ident = identify(subject, recording, progress=True)
    out = write_identification(args.out, ident)
    print(identification_text(ident))
    for name in ("subject.toml", "identification.json"):
        print(f"wrote {out / name}")
    return 0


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
    import json

    from hneuro.io.settings import SCHEMAS, json_schema, markdown_block, text_table

    if args.markdown:
        raise ConfigError(None, "--markdown", "replaced by --format markdown")
    names = [args.kind] if args.kind else list(SCHEMAS)
    if args.format == "json":  # one document, {kind: schema}, whether one kind or all
        print(json.dumps({n: json_schema(SCHEMAS[n]) for n in names}, indent=2,
                         ensure_ascii=False))
        return 0
    width = shutil.get_terminal_size((100, 24)).columns  # $COLUMNS, the terminal, else 100
    for i, name in enumerate(names):
        if i:
            print()
        if args.format == "markdown":  # docs/configuration.md's tables, marker comments included
            print(markdown_block(SCHEMAS[name]))
        else:
            if len(names) > 1:
                print(f"# {SCHEMAS[name].title}")
            print(text_table(SCHEMAS[name], width))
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


def _cmd_serve(args) -> int:
    import logging
    import signal

    from hneuro.device.endpoint import check_endpoint
    from hneuro.device.server import ControllerServer, serve
    from hneuro.io.subject import load_subject
    from hneuro.sim.closedloop import ClosedLoop

    endpoint = check_endpoint(args.bind, option="--bind", allow_remote=args.allow_remote)
    subject = load_subject(args.subject)
    scenario = _scenario(args)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="hneuro serve: %(levelname)s: %(message)s")
    _say_building(subject.name, scenario)
    server = ControllerServer(ClosedLoop(subject, scenario))
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    serve(server, endpoint, stop=lambda: bool(stopping),
          on_bound=lambda e: print(f"serving {subject.name} on {e} (protocol "
                                   f"{_protocol_version()}); Ctrl-C stops", flush=True))
    print(f"served {server.swings} swing(s), refused {server.refusals} message(s)")
    return 0


def _protocol_version() -> int:
    from hneuro.device.protocol import PROTOCOL_VERSION

    return PROTOCOL_VERSION


def _cmd_device_sim(args) -> int:
    from hneuro.device.devicesim import DEVICE_FILE, fly
    from hneuro.device.endpoint import check_endpoint
    from hneuro.io.subject import load_subject
    from hneuro.sim.closedloop import ClosedLoop

    endpoint = check_endpoint(args.connect, option="--connect", allow_remote=args.allow_remote)
    subject = load_subject(args.subject)
    scenario = _scenario(args)
    plant = load_subject(args.plant_subject) if args.plant_subject else None
    print(f"building the device's plant for {(plant or subject).name} …", flush=True)
    loop = ClosedLoop(subject, scenario, plant_subject=plant)
    print(f"connecting to {endpoint} …", flush=True)
    run = fly(loop, endpoint, say=lambda line: print(line, flush=True),
              timeout_s=args.timeout)
    out = run.save(args.out)
    d = run.summary
    lat = d["latency_s"]
    ms = [("—" if lat[k] is None else f"{1e3 * lat[k]:.2f}") for k in ("p50", "p99", "max")]
    print(f"{d['periods']} periods, {d['commands']} commands, {d['deadline_misses']} deadline "
          f"miss(es), {d['refused']} refused; latency p50 {ms[0]} ms, p99 {ms[1]} ms, max "
          f"{ms[2]} ms")
    print(f"wrote {out} (summary.json, trajectory.csv, {DEVICE_FILE}, …)")
    if d["watchdog"]["tripped"]:
        print(f"hneuro: error: {d['watchdog']['message']}", file=sys.stderr)
        return 1
    return 0


def _cmd_examples(args) -> int:
    from hneuro.io.bundled import bundled

    found = bundled()
    kind_w = max((len(b.kind) for b in found), default=0)
    name_w = max((len(b.name) for b in found), default=0)
    path_w = max((len(str(b.path)) for b in found), default=0)
    for b in found:  # one line each, so the list greps
        print(f"{b.kind:<{kind_w}} {b.name:<{name_w}}  {str(b.path):<{path_w}}  {b.description}")
    return 0


# A subject is resolved (and a bad one reported in one line) by load_subject, not by argparse.
_SUBJECT_HELP = "subject TOML file, or the name of a bundled one (hneuro examples)"

# What each solver is for, as controller.solver's declaration says (hneuro.io.settings).
_SOLVER_USE = {"ipopt": "each step's NLP solved to convergence, ~10x slower than the 20 ms "
                        "step: for reproducing the paper (experiments/default_solver)",
               "rti": "one SQP iteration on HPIPM per step, within the device's 20 ms step"}


def _solver_help(default: str | None) -> str:
    """``--solver``'s help: the default first, then what the other is for. ``default`` None:
    the scenario's, named from controller.solver's declared default, so a change of that
    default changes this text too."""
    if default is None:
        base = SCENARIO.default("controller.solver")
        said = f"default: the scenario's [controller] solver, {base} unless it sets one"
    else:
        base, said = default, f"default: {default}"
    order = [base, *(s for s in SOLVERS if s != base)]
    return f"the OCP solver ({said}). " + "; ".join(f"{s}: {_SOLVER_USE[s]}" for s in order)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


# ----------------------------------------------------------------------------- output paths
def _has_files(*names: str) -> Callable[[Path], bool]:
    return lambda folder: all((folder / n).is_file() for n in names)


def _has_any(*names: str) -> Callable[[Path], bool]:
    return lambda folder: any((folder / n).is_file() for n in names)


def _is_run(folder: Path) -> bool:
    from hneuro.io.runfolder import SUMMARY_FILE, TRAJECTORY_FILE

    return _has_files(SUMMARY_FILE, TRAJECTORY_FILE)(folder)


def _is_session(folder: Path) -> bool:
    from hneuro.io.sessionfolder import is_session

    return is_session(folder)


def _is_figures(folder: Path) -> bool:
    """What ``hneuro plot --out`` leaves: PNGs only, or the run or session folder the figures
    belong beside (their default place)."""
    entries = list(folder.iterdir())
    return (all(p.is_file() and p.suffix == ".png" for p in entries)
            or _is_run(folder) or _is_session(folder))


@dataclass(frozen=True)
class _Output:
    """What a command writes at one path option, declared beside the option
    (``set_defaults(output_path=...)``) and claimed by :func:`_claim_output` before any work.

    ``folder``: the output is a folder, else a file. A folder that is not empty is either a
    previous output of the same command (``previous`` recognises its files; ``kind`` names it),
    whose files matching ``clears`` are removed before the new ones are written, or anything
    else, which is refused unless ``--force`` clears it. ``keep``: (option, attribute) of the
    flag that continues a previous output instead (``--resume``), which then must be one;
    ``refuse_previous``: without that flag a previous output is refused rather than cleared
    (a campaign's trials are hours of work, continued far more often than replaced).
    """

    option: str
    attr: str
    folder: bool = False
    kind: str = ""
    previous: Callable[[Path], bool] | None = None
    clears: str = "*"
    keep: tuple[str, str] | None = None
    refuse_previous: bool = False


@dataclass
class _Aside:
    """Files moved out of an output folder before a command runs (to a hidden sibling folder,
    a rename on the same disk): dropped once the command has written anything there, put back
    if it wrote nothing (bad input found inside the command, Ctrl-C before the first file), so
    that a typo never costs a previous result. ``left``: the names the folder kept."""

    folder: Path
    store: Path
    left: frozenset[str]

    def finish(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        if not {p.name for p in self.folder.iterdir()} - self.left:
            for p in self.store.iterdir():
                p.rename(self.folder / p.name)
        shutil.rmtree(self.store, ignore_errors=True)


def _listing(folder: Path, limit: int = 3) -> str:
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir())
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def _unsafe_to_clear(folder: Path) -> str:
    """Why ``--force`` must not clear ``folder`` (empty: it may)."""
    here, target = Path.cwd().resolve(), folder.resolve()
    if target == here or target in here.parents:
        return "it holds the current directory"
    if target == Path.home().resolve():
        return "it is the home directory"
    if (target / ".git").exists():
        return "it is a git work tree"
    return ""


def _move_aside(folder: Path, pattern: str) -> _Aside | None:
    entries = list(folder.glob(pattern))
    if not entries:
        return None
    store = Path(tempfile.mkdtemp(prefix=f".{folder.name}.hneuro-old-", dir=folder.parent))
    for p in entries:
        p.rename(store / p.name)
    return _Aside(folder, store, frozenset(p.name for p in folder.iterdir()))


def _check_path(option: str, path: Path, folder: bool) -> None:
    """A path that cannot be what the command writes: a folder where a file stands (or the
    other way round), or a path below a file."""
    if folder and path.exists() and not path.is_dir():
        raise ConfigError(None, option, f"{path} is a file; the output is a folder")
    if not folder and path.is_dir():
        raise ConfigError(None, option, f"{path} is a folder; the output is a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(None, option, f"{parent} is a file, so {path} cannot be made")
            break


def _claim_output(args: argparse.Namespace) -> _Aside | None:
    """Check, before any work, the output path the command declares (its ``output_path``
    default, an :class:`_Output`), and empty a folder that is to be replaced; the files
    moved out are what :meth:`_Aside.finish` drops or restores."""
    out: _Output | None = getattr(args, "output_path", None)
    value = getattr(args, out.attr) if out is not None else None
    if value is None:
        return None
    path = Path(value)
    _check_path(out.option, path, out.folder)
    if not out.folder:
        return None
    force = getattr(args, "force", False)
    keep = out.keep is not None and getattr(args, out.keep[1])
    if keep and force:
        raise ConfigError(None, "--force", f"clears the folder that {out.keep[0]} would "
                                           "continue; give one, not both")
    if not path.is_dir() or not any(path.iterdir()):
        return None
    previous = out.previous is not None and out.previous(path)
    if keep:
        if not previous:
            raise ConfigError(None, out.option, f"{path} is not a {out.kind} ({_listing(path)}); "
                                                f"{out.keep[0]} continues one")
        return None
    if force:
        why = _unsafe_to_clear(path)
        if why:
            raise ConfigError(None, "--force", f"will not clear {path}: {why}")
        return _move_aside(path, "*")
    if not previous:
        raise ConfigError(None, out.option, f"{path} is not empty and not a {out.kind} "
                          f"({_listing(path)}); choose another folder, or give --force to "
                          "clear it")
    if out.refuse_previous:
        raise ConfigError(None, out.option, f"{path} is a {out.kind} already "
                          f"({_listing(path)}); give {out.keep[0]} to continue it, or --force "
                          "to clear it and start again")
    return _move_aside(path, out.clears)


def _out_folder(p: argparse.ArgumentParser, output: _Output, help: str, **kw: Any) -> None:
    """The option of a command's output folder and ``--force``, its declaration beside them."""
    p.add_argument(output.option, type=Path, metavar="FOLDER", help=help, **kw)
    if output.refuse_previous:
        unless = (f"a previous {output.kind} is refused ({output.keep[0]} continues it), and so "
                  "is any other non-empty folder")
    else:
        unless = (f"a previous {output.kind} is replaced and any other non-empty folder "
                  "refused")
    p.add_argument("--force", action="store_true",
                   help=f"clear {output.option} first, whatever it holds; without it {unless}")
    p.set_defaults(output_path=output)


# ----------------------------------------------------------------------------- the parser
def _loop_arguments(p: argparse.ArgumentParser, *, solver: str | None, seed_help: str,
                    plant: bool = True) -> None:
    """The arguments of a closed loop, shared by ``run``, ``walk``, ``serve`` and
    ``device-sim`` (``plant``: the command simulates the person)."""
    p.add_argument("subject", metavar="SUBJECT", help=_SUBJECT_HELP)
    p.add_argument("--scenario", default=None, metavar="SCENARIO",
                   help="scenario TOML file or bundled name: each swing's controller, "
                        "disturbance, fatigue floors (default: the device's loop; `paper`: "
                        "the paper's Section V)")
    if plant:
        p.add_argument("--plant-subject", default=None, metavar="PERSON",
                       help="the person the plant simulates (a subject file or bundled name; "
                            "default SUBJECT, the controller's model); a scenario [mismatch] "
                            "applies to it")
    p.add_argument("--safety", choices=SAFETY_FORMS, default=None,
                   help="safety form (default: the scenario's [controller] safety)")
    p.add_argument("--no-fatigue-cbf", action="store_true",
                   help="drop the fatigue ZCBFs (μ_pf, μ_df ≥ μ₀) from the MPC")
    p.add_argument("--solver", choices=SOLVERS, default=solver, help=_solver_help(solver))
    p.add_argument("--no-disturbance", action="store_true",
                   help="switch the scenario's disturbance off")
    p.add_argument("--seed", type=int, default=None, metavar="SEED", help=seed_help)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set any scenario key (hneuro schema scenario), e.g. --set "
                        "controller.gamma_obstacle=30; repeatable")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hneuro", description="Robust MPC with zeroing CBFs for a hybrid neuroprosthesis.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                help="what to do; hneuro COMMAND -h lists its options")
    _file_commands(sub)
    _loop_commands(sub)
    _device_commands(sub)
    _calibration_commands(sub)
    _study_commands(sub)
    _output_commands(sub)
    return parser


def _file_commands(sub) -> None:
    """The commands about files: a subject's URDF and model, the examples, the schema."""
    p = sub.add_parser("urdf", help="write a subject's URDF")
    p.add_argument("subject", metavar="SUBJECT", help=_SUBJECT_HELP)
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output URDF path")
    p.set_defaults(func=_cmd_urdf, output_path=_Output("--output", "output"))

    p = sub.add_parser("info", help="print a subject's model summary")
    p.add_argument("subject", nargs="?", default="example", metavar="SUBJECT",
                   help=_SUBJECT_HELP + " (default: example)")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("examples", help="list the bundled subjects and campaign specs")
    p.set_defaults(func=_cmd_examples)

    p = sub.add_parser("schema", help="every configuration key: type, unit, default, range")
    p.add_argument("kind", nargs="?", choices=tuple(SCHEMAS),
                   help="one kind of file (default: all)")
    p.add_argument("--format", choices=("text", "markdown", "json"), default="text",
                   help="text: a table wrapped to the terminal (default); markdown: the "
                        "tables of docs/configuration.md, marker comments included; json: "
                        "every key with its type, unit, default, bounds or choices and "
                        "description, as "
                        "{kind: schema}")
    # the old flag, so a script that still gives it learns its new spelling in one line
    p.add_argument("--markdown", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_schema)


def _loop_commands(sub) -> None:
    """The commands that run the closed loop: one swing, a walking session."""
    p = sub.add_parser("run", help="one closed-loop swing; writes summary.json, trajectory.csv")
    _loop_arguments(p, solver=None, seed_help="draw random disturbance phases from this seed")
    p.add_argument("--view", action="store_true", help="stream the run to meshcat")
    _out_folder(p, _Output("--out", "out", folder=True, kind="run folder", previous=_is_run),
                help="run folder (summary.json, trajectory.csv, ...)", required=True)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("walk", help="a session of many swings, fatigue carried over: "
                                    "steps.csv, session.json, a run folder per swing")
    _loop_arguments(p, solver="rti", seed_help="swing k draws random disturbance phases from "
                                               "(SEED, k)")
    p.add_argument("--session", default=None, metavar="SESSION",
                   help="session TOML file or bundled name (default: 20 steps over the "
                        "scenario's obstacle)")
    p.add_argument("--steps", type=_positive_int, default=None, metavar="N",
                   help="swings to walk (default: the session's walk.steps)")
    _out_folder(p, _Output("--out", "out", folder=True, kind="session folder",
                           previous=_is_session),
                help="session folder (session.json, steps.csv, steps/NNN/)", required=True)
    p.set_defaults(func=_cmd_walk)


def _device_commands(sub) -> None:
    """The controller behind a socket, and a simulated device that talks to it."""
    from hneuro.device.protocol import DEFAULT_ENDPOINT

    remote = ("allow an endpoint that is not loopback (127.0.0.1): the controller is then "
              "reachable from other machines, unauthenticated")
    p = sub.add_parser("serve", help="run the controller as a ZeroMQ server a device's loop "
                                     "talks to (docs/device.md)")
    _loop_arguments(p, solver=None, plant=False,
                    seed_help="draw random disturbance phases from this seed")
    p.add_argument("--bind", default=DEFAULT_ENDPOINT, metavar="ENDPOINT",
                   help=f"where to listen (default {DEFAULT_ENDPOINT}; tcp://127.0.0.1:* "
                        "picks a free port and prints it)")
    p.add_argument("--allow-remote", action="store_true", help=remote)
    p.set_defaults(func=_cmd_serve)

    p = sub.add_parser("device-sim", help="a simulated device: one swing against hneuro serve "
                                          "in wall-clock time; a run folder plus device.csv")
    _loop_arguments(p, solver=None,
                    seed_help="draw random disturbance phases from this seed")
    p.add_argument("--connect", default=DEFAULT_ENDPOINT, metavar="ENDPOINT",
                   help=f"the server's endpoint (default {DEFAULT_ENDPOINT})")
    p.add_argument("--allow-remote", action="store_true", help=remote)
    p.add_argument("--timeout", type=float, default=60.0, metavar="SECONDS",
                   help="how long to wait for the server's handshake (default 60 s)")
    _out_folder(p, _Output("--out", "out", folder=True, kind="run folder", previous=_is_run),
                help="run folder (summary.json, trajectory.csv, device.csv, ...)", required=True)
    p.set_defaults(func=_cmd_device_sim)


def _calibration_commands(sub) -> None:
    """Learning the person: a calibration session's recording, and the fit of a subject."""
    p = sub.add_parser("calibrate", help="run a calibration protocol on the person: "
                                         "recording.csv, recording.json")
    p.add_argument("subject", metavar="SUBJECT", help=_SUBJECT_HELP + " (the device's)")
    p.add_argument("--plant-subject", default=None, metavar="PERSON",
                   help="the person calibrated (a subject file or bundled name; default "
                        "SUBJECT); a scenario [mismatch] applies to it")
    p.add_argument("--scenario", default=None, metavar="SCENARIO",
                   help="scenario TOML file or bundled name: the device's sensing (noise, "
                        "delay) and the person's FES delay (default: the paper's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set any scenario key, e.g. --set sensing.q_noise_rad=0.002; "
                        "repeatable")
    p.add_argument("--protocol", default=None, metavar="PROTOCOL",
                   help="calibration protocol TOML file or bundled name (default: default; "
                        "hneuro schema calibration lists its keys)")
    p.add_argument("--seed", type=int, default=0, metavar="SEED",
                   help="seed of the measurement noise (default 0)")
    _out_folder(p, _Output("--out", "out", folder=True, kind="recording folder",
                           previous=_has_files("recording.json")),
                help="recording folder (recording.csv, recording.json)", required=True)
    p.set_defaults(func=_cmd_calibrate, safety=None, solver=None, no_fatigue_cbf=False,
                   no_disturbance=False)

    p = sub.add_parser("identify", help="fit a subject to a calibration recording: "
                                        "subject.toml, identification.json")
    p.add_argument("subject", metavar="SUBJECT",
                   help=_SUBJECT_HELP + ": the starting values (the prior)")
    p.add_argument("recording", type=Path, metavar="CAL",
                   help="recording folder (recording.csv, recording.json): hneuro calibrate's "
                        "or a lab's own in that format")
    _out_folder(p, _Output("--out", "out", folder=True, kind="identification folder",
                           previous=_has_files("identification.json")),
                help="identification folder (subject.toml, identification.json)",
                required=True)
    p.set_defaults(func=_cmd_identify)


def _study_commands(sub) -> None:
    """The paper's experiment, the bench, campaigns and their reports."""
    p = sub.add_parser("paper", help="the paper's Section V experiment, figures and sweeps")
    _out_folder(p, _Output("--out", "out", folder=True, kind="paper folder",
                           previous=_has_files("results.json")),
                help="paper folder (results.json, results.md, figures)", required=True)
    p.add_argument("--solver", choices=SOLVERS, default="ipopt", help=_solver_help("ipopt"))
    p.add_argument("--quick", action="store_true", help="two points per sweep instead of six")
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("bench", help="per-step cost of Ipopt, RTI and the acados and do-mpc peers")
    _out_folder(p, _Output("--out", "out", folder=True, kind="bench folder",
                           previous=_has_files("bench.json"),
                           keep=("--report-only", "report_only")),
                help="bench folder (bench.json, report.md; default: out/bench)",
                default=Path("out/bench"))
    p.add_argument("--horizons", default="10,20,40,80",  # hneuro.studies.bench.HORIZONS
                   metavar="N,N,...", help="comma-separated horizons N to time")
    p.add_argument("--no-peer", action="store_true", help="skip the peers (acados, do-mpc)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write report.md in --out from its bench.json")
    p.add_argument("--docs", type=Path, default=None, metavar="MD",
                   help="also regenerate this file's generated block from --out's bench.json "
                   "(docs/speed.md, with --out experiments/bench)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("campaign", help="many disturbed swings on Dask: trials.csv, report.md")
    p.add_argument("spec", metavar="SPEC", help="campaign TOML file, or the name of a bundled one")
    _out_folder(p, _Output("--out", "out", folder=True, kind="campaign folder",
                           previous=_has_any("trials.csv", "campaign.json"),
                           keep=("--resume", "resume"), refuse_previous=True),
                help="campaign folder (trials.csv, report.md, figures)", required=True)
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="local Dask worker processes (default: one per CPU)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign in --out, skipping its finished trials")
    p.set_defaults(func=_cmd_campaign)

    p = sub.add_parser("report", help="regenerate a campaign's or the paper experiment's "
                                      "report.md from its committed table alone")
    p.add_argument("folder", type=Path, metavar="FOLDER",
                   help="campaign folder (trials.csv or trials.csv.gz) or paper folder "
                        "(results.json)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="report file (default FOLDER/report.md)")
    p.set_defaults(func=_cmd_report, output_path=_Output("--out", "out"))


def _output_commands(sub) -> None:
    """The commands that show a finished run or session."""
    p = sub.add_parser("view", help="replay a run or session folder in meshcat, or export one "
                                    "HTML file")
    p.add_argument("run_dir", type=Path, metavar="RUN",
                   help="run folder (hneuro run) or session folder (hneuro walk)")
    p.add_argument("--html", type=Path, default=None, metavar="FILE",
                   help="write a self-contained HTML file instead of serving the replay")
    p.set_defaults(func=_cmd_view, output_path=_Output("--html", "html"))

    p = sub.add_parser("plot", help="write a run or session folder's figures (PNG)")
    p.add_argument("run_dir", type=Path, metavar="RUN",
                   help="run folder (hneuro run) or session folder (hneuro walk)")
    _out_folder(p, _Output("--out", "out", folder=True, kind="folder of figures",
                           previous=_is_figures, clears="*.png"),
                help="folder for the PNGs (default: RUN itself)", default=None)
    p.set_defaults(func=_cmd_plot)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    aside = None
    try:
        aside = _claim_output(args)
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
    finally:
        if aside is not None:
            aside.finish()


if __name__ == "__main__":
    sys.exit(main())
