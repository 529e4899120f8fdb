"""The layer order, checked on the source: each stage imports only the stages before it.

    hneuro.io → hneuro.model → hneuro.control → hneuro.sim → hneuro.campaign
                                                           ↘ hneuro.device (serve, device-sim)
                          ↘ hneuro.identification (a fit to a recording) ↗
                                                           ↘ hneuro.studies (the paper, the bench)
    hneuro.solvers: generic, imports nothing else of hneuro (the control stage uses it)
    hneuro.viz: reads runs; may import any stage, and none imports it but the CLI

Every import statement counts, also those inside functions. Reading a subject or scenario
file must not load the numerical stack: checked by importing in a fresh interpreter.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"hneuro": "hneuro", "solvers": "hneuro.solvers", "viz": "hneuro.viz"}
ORDER = ("io", "model", "control", "sim", "campaign")
ALLOWED = {
    "hneuro.solvers": {"hneuro.solvers"},
    **{f"hneuro.{stage}": {f"hneuro.{s}" for s in ORDER[: i + 1]} | (
        {"hneuro.solvers"} if i >= ORDER.index("control") else set())
       for i, stage in enumerate(ORDER)},
    # the fit of a subject to a recording: it sees what a device records, never the simulation
    "hneuro.identification": {"hneuro.io", "hneuro.model", "hneuro.identification"},
    # beside the campaigns, not above or below them
    "hneuro.studies": {f"hneuro.{s}" for s in ORDER[:4]} | {"hneuro.studies", "hneuro.solvers"},
    "hneuro.viz": {f"hneuro.{s}" for s in ORDER} | {"hneuro.viz", "hneuro.studies",
                                                    "hneuro.solvers", "hneuro.identification"},
    "hneuro.cli": {"*"},  # the composition root
    "hneuro": set(),  # the package's __init__ names its exports as strings, imported lazily
}
# a campaign's identified model calibrates (sim) and identifies the trial's person
ALLOWED["hneuro.campaign"] |= {"hneuro.identification"}
# the controller behind a socket and a simulated device: beside the campaigns, above sim
ALLOWED["hneuro.device"] = {f"hneuro.{s}" for s in ORDER[:4]} | {"hneuro.device",
                                                                "hneuro.solvers"}
HEAVY = ("pinocchio", "casadi", "proxsuite")


def _modules():
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            yield path, ".".join([package, *parts])


def _stage(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base if is_pkg else base[:-1]
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.add(name)
            out |= {f"{name}.{a.name}" for a in node.names}  # `from hneuro import viz`
    return {m for m in out if m == "hneuro" or m.startswith("hneuro.")}


def _stages_of(names: set[str]) -> set[str]:
    known = set(ALLOWED) - {"hneuro"}
    return {_stage(n) for n in names if _stage(n) in known}


def test_every_module_has_a_stage():
    stages = {_stage(m) for _, m in _modules()}
    assert stages <= set(ALLOWED), stages - set(ALLOWED)


@pytest.mark.parametrize("path,module", list(_modules()), ids=lambda x: str(x))
def test_imports_follow_the_layer_order(path, module):
    allowed = ALLOWED[_stage(module)]
    if "*" in allowed:
        return
    bad = _stages_of(_imports(path, module)) - allowed - {_stage(module)}
    assert not bad, f"{path.relative_to(ROOT)} ({_stage(module)}) imports {sorted(bad)}"


def test_the_checker_sees_a_violation(tmp_path):
    """The rule can fail: an upward import (io → sim) is reported, also inside a function."""
    f = tmp_path / "bad.py"
    f.write_text("def f():\n    from hneuro.sim.closedloop import ClosedLoop\n")
    assert _stages_of(_imports(f, "hneuro.io.bad")) - ALLOWED["hneuro.io"] == {"hneuro.sim"}
    f.write_text("from ..sim import closedloop\n")
    assert _stages_of(_imports(f, "hneuro.io.bad")) == {"hneuro.sim"}


def test_loading_bundled_files_leaves_the_numerical_stack_unimported():
    """Subjects, the default scenario and the campaign specs (which load theirs)."""
    code = f"""
import json, sys
from hneuro.io.bundled import SUBJECTS_DIR
from hneuro.io.scenario import load_scenario
from hneuro.io.subject import load_subject
subjects = sorted(SUBJECTS_DIR.glob("*.toml"))
for path in subjects:
    load_subject(path)
load_scenario(None)
from hneuro.campaign.spec import load_campaign  # a spec loads its subjects and scenario too
for path in sorted((SUBJECTS_DIR.parent.parent / "campaigns").glob("*.toml")):
    load_campaign(path)
print(json.dumps({{"n": len(subjects), "loaded": [m for m in {HEAVY!r} if m in sys.modules]}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["n"] >= 3
    assert result["loaded"] == []


def test_the_numerical_stack_check_can_fail():
    code = f"import sys; import hneuro.model.leg; print([m for m in {HEAVY!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert "casadi" in out.stdout and "pinocchio" in out.stdout
