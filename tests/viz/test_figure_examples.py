"""docs/images/figures/after_*.png are what today's plots draw from the committed run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "experiments" / "scripts" / "figure_examples.py"


def _script():
    spec = importlib.util.spec_from_file_location("figure_examples", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_after_figures_are_current(tmp_path):
    script = _script()
    drawn = script.draw_after(tmp_path)
    assert [p.name for p in drawn] == ["after_toe_path.png", "after_actuation.png"]
    for path in drawn:
        committed = mpimg.imread(script.FIGURES / path.name)
        new = mpimg.imread(path)
        assert committed.shape == new.shape, f"{path.name}: rerun {SCRIPT.name}"
        # fonts may render a few pixels differently elsewhere; a changed word of a title
        # changes a few thousand
        changed = (np.abs(committed - new).max(axis=-1) > 0.1).mean()
        assert changed < 1e-3, f"{path.name}: {changed:.2%} of its pixels; rerun {SCRIPT.name}"
    for name in ("before_toe_path.png", "before_actuation.png"):
        assert (script.FIGURES / name).stat().st_size > 10_000
