"""The example figures of docs/images/figures/: a run's toe path and actuation, as drawn now and
as they were drawn before the figures spoke a clinician's words and units (issue 28).

    .venv/bin/python experiments/scripts/figure_examples.py [--before REV] [--out DIR]

Draws ``after_toe_path.png`` and ``after_actuation.png`` with today's
:mod:`hneuro.viz.plots` from the committed run in ``docs/images/figures/run/`` (``hneuro run
example``: its ``summary.json``, ``trajectory.csv`` and ``toe_samples.csv``, the ``leg.urdf``
the run reader requires and the ``subject.toml`` that gives the motors' peak torques). With
``--before REV`` it also draws ``before_*.png`` with ``viz/plots.py`` and ``viz/rundata.py`` as
they were at git revision REV, read with ``git show`` (nothing is checked out); the committed
ones are from e4a9fed1fc1f1e88dd3d6550dca9b5a646bef75f.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import types
from pathlib import Path

from hneuro.viz import plots
from hneuro.viz.rundata import load_run

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ROOT / "docs" / "images" / "figures"
RUN = FIGURES / "run"
SHOWN = ("toe_path", "actuation")  # the two figures the note compares


def _module_at(rev: str, path: str, name: str, replace: dict[str, str]) -> types.ModuleType:
    """The module in ``path`` as it was at ``rev``, its imports renamed by ``replace``."""
    source = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    for old, new in replace.items():
        source = source.replace(old, new)
    module = types.ModuleType(name)
    module.__file__ = f"{rev}:{path}"
    sys.modules[name] = module  # dataclasses look their module up while the class is built
    exec(compile(source, module.__file__, "exec"), module.__dict__)
    return module


def draw_after(out: Path) -> list[Path]:
    """Today's figures of the committed run."""
    run = load_run(RUN)
    return [getattr(plots, f"{name}_figure")(run, out / f"after_{name}.png") for name in SHOWN]


def draw_before(rev: str, out: Path) -> list[Path]:
    """The figures of the committed run as revision ``rev`` drew them (its plots and rundata,
    today's everything else)."""
    rundata = _module_at(rev, "viz/rundata.py", "_before_rundata", {})
    old = _module_at(rev, "viz/plots.py", "_before_plots",
                     {"from hneuro.viz.rundata import": "from _before_rundata import"})
    run = rundata.load_run(RUN)
    return [getattr(old, f"{name}_figure")(run, out / f"before_{name}.png") for name in SHOWN]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", metavar="REV", default=None,
                        help="also draw before_*.png as git revision REV did")
    parser.add_argument("--out", type=Path, default=FIGURES, help="folder for the PNGs")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    paths = draw_after(args.out)
    if args.before:
        paths += draw_before(args.before, args.out)
    for path in paths:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
