"""The folders solvers/ and viz/ install into the hneuro namespace."""

import importlib
from pathlib import Path


def test_namespace_mapping():
    solvers = importlib.import_module("hneuro.solvers")
    viz = importlib.import_module("hneuro.viz")
    assert Path(solvers.__file__).parent.name == "solvers"
    assert Path(viz.__file__).parent.name == "viz"
