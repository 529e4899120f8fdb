"""Shared fixtures: subjects and their models are built once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import hneuro
from hneuro.io.bundled import subject_path

# Compile what is not cached before using it (not in the background, the default for users), so
# a test sees the same functions whatever the cache held; commands run by tests inherit it.
os.environ.setdefault("HNEURO_CODEGEN", "wait")


@pytest.fixture(scope="session")
def example_subject() -> hneuro.Subject:
    return hneuro.load_subject(subject_path("example"))


@pytest.fixture(scope="session")
def small_subject() -> hneuro.Subject:
    return hneuro.load_subject(subject_path("small"))


@pytest.fixture(scope="session")
def example_system(example_subject) -> hneuro.Neuroprosthesis:
    return hneuro.Neuroprosthesis(example_subject)


def model_subject_toml(path: Path, extra: str = "", **override) -> Path:
    """Write a [model] subject file (example-robot-data's human URDF, its left leg) to ``path``;
    ``override`` replaces HUMAN_LEFT_LEG's entries, ``extra`` is appended TOML."""
    from hneuro.io.bundled import HUMAN_LEFT_LEG, example_robot_data_urdf

    cfg = {**HUMAN_LEFT_LEG, **override}
    joints = ", ".join(f'"{j}"' for j in cfg["joints"])
    path.write_text(f"""
[model]
urdf = "{example_robot_data_urdf()}"
joints = [{joints}]
endpoint_frame = "{cfg['endpoint_frame']}"
endpoint_offset_m = {list(cfg['endpoint_offset_m'])}
forward_axis = "{cfg['forward_axis']}"
up_axis = "{cfg['up_axis']}"
joint_signs = {list(cfg['joint_signs'])}
""" + extra)
    return path
