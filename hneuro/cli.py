"""The ``hneuro`` command line. Bad input: one line on stderr naming file, key and problem,
exit status 2, no traceback."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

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


COMMANDS = {}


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

    for name, (register, _) in COMMANDS.items():
        register(sub, name)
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
