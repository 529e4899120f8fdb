"""The ``hneuro`` command line. Bad input: one line on stderr naming file, key and problem,
exit status 2, no traceback."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .barriers import SAFETY_FORMS
from .controller import SOLVERS
from .errors import ConfigError
from .examples import DEFAULT_SUBJECT


def _cmd_urdf(args) -> int:
    from .subject import load_subject
    from .urdfgen import subject_urdf

    subject = load_subject(args.subject)
    text = subject_urdf(subject)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out} ({subject.name})")
    return 0


def _cmd_info(args) -> int:
    from .leg import Leg
    from .subject import load_subject

    subject = load_subject(args.subject)
    leg = Leg.from_subject(subject)
    print(leg.summary())
    print(f"  symbolic twin: {leg.casadi_backend}")
    return 0


def _cmd_run(args) -> int:
    from .closedloop import ClosedLoop
    from .scenario import load_scenario
    from .subject import load_subject

    subject = load_subject(args.subject)
    scenario = load_scenario(args.scenario)
    loop = ClosedLoop(subject, scenario, solver=args.solver, safety=args.safety,
                      fatigue_cbf=not args.no_fatigue_cbf)
    on_step = None
    if args.view:
        from .viz.live import LiveView  # viz depends on hneuro, never the other way round

        view = LiveView(loop)
        print(f"meshcat: {view.url}", flush=True)
        on_step = view.update
    result = loop.run(disturbance=not args.no_disturbance, seed=args.seed, on_step=on_step)
    out = result.save(args.out)
    s = result.summary
    print(f"{subject.name} {s['safety']}/{s['solver']}: collided={s['collided']} "
          f"min_clearance={1000 * s['min_clearance_m']:+.1f} mm reached={s['reached_target']} "
          f"final_error={1000 * s['final_error_m']:.1f} mm min_mu_df={s['min_mu']['df']:.5f} "
          f"solve median={1000 * s['solve_time_s']['median']:.1f} ms "
          f"failures={s['solver_failures']} -> {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hneuro", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("urdf", help="write a subject's URDF")
    p.add_argument("subject", type=Path, help="subject TOML file")
    p.add_argument("-o", "--output", required=True, help="output URDF path")
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("info", help="print a subject's model summary")
    p.add_argument("subject", type=Path, nargs="?", default=DEFAULT_SUBJECT)
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("run", help="one closed-loop swing; writes summary.json, trajectory.csv")
    p.add_argument("subject", type=Path, help="subject TOML file")
    p.add_argument("--scenario", type=Path, default=None, help="scenario TOML file")
    p.add_argument("--safety", choices=SAFETY_FORMS, default="robust")
    p.add_argument("--no-fatigue-cbf", action="store_true", help="drop the fatigue ZCBFs")
    p.add_argument("--solver", choices=SOLVERS, default="ipopt")
    p.add_argument("--no-disturbance", action="store_true")
    p.add_argument("--seed", type=int, default=None,
                   help="draw random disturbance phases from this seed")
    p.add_argument("--view", action="store_true", help="stream the run to meshcat")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=_cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"hneuro: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hneuro: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
