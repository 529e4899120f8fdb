"""Packaging: the folders solvers/ and viz/ install into the hneuro namespace, and a plain wheel
carries every module and the bundled data (leg template, example subjects, campaign specs).

The wheel is built here (a few seconds) and only listed; installing it into a fresh virtual
environment and running ``hneuro`` from another folder is .ci/run's job (it downloads the
dependencies, a minute or more).
"""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_namespace_mapping():
    solvers = importlib.import_module("hneuro.solvers")
    viz = importlib.import_module("hneuro.viz")
    assert Path(solvers.__file__).parent.name == "solvers"
    assert Path(viz.__file__).parent.name == "viz"


def _package_dirs() -> dict[str, str]:
    """Installed package name -> checkout folder, as pyproject.toml maps them."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapped = config["package-dir"]
    dirs = {}
    for package in config["packages"]:
        # A package not mapped itself lies inside its nearest mapped parent's folder.
        parent = max((p for p in mapped if package == p or package.startswith(p + ".")), key=len)
        dirs[package] = str(Path(mapped[parent], *package[len(parent):].split(".")[1:]))
    return dirs


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory) -> set[str]:
    # Build from a copy of what the build reads: an in-tree build would leave build/ behind,
    # whose stale modules setuptools packs into the next wheel, and would race a concurrent one.
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for folder in {d.split("/")[0] for d in _package_dirs().values()}:
        shutil.copytree(ROOT / folder, src / folder,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                           str(dist), str(src)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (wheel,) = dist.glob("hneuro-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        return set(zf.namelist())


def test_wheel_carries_the_bundled_data(wheel_names):
    assert "hneuro/urdf/leg.urdf" in wheel_names
    subjects = sorted((ROOT / "urdf" / "subjects").glob("*.toml"))
    specs = sorted((ROOT / "campaigns").glob("*.toml"))
    assert len(subjects) >= 3 and len(specs) >= 2
    for path in subjects:
        assert f"hneuro/urdf/subjects/{path.name}" in wheel_names
    protocols = sorted((ROOT / "campaigns" / "protocols").glob("*.toml"))
    assert protocols
    for path in protocols:
        assert f"hneuro/campaigns/protocols/{path.name}" in wheel_names
    for path in specs:
        assert f"hneuro/campaigns/{path.name}" in wheel_names
    # The measured campaign reports document the checkout; they are not package data.
    assert not [n for n in wheel_names if n.endswith("_report.md")]


def test_wheel_carries_every_module(wheel_names):
    dirs = _package_dirs()
    for package, folder in dirs.items():
        for module in (ROOT / folder).glob("*.py"):
            name = f"{package.replace('.', '/')}/{module.name}"
            assert name in wheel_names, f"{folder}/{module.name} is not in the wheel"
    # Every folder of code in the checkout is a listed package (packages is an explicit list).
    listed = {ROOT / d for d in dirs.values()}
    for top in {ROOT / d.split("/")[0] for d in dirs.values()}:
        for init in top.rglob("__init__.py"):
            assert init.parent in listed, f"{init.parent.relative_to(ROOT)} is not packaged"
