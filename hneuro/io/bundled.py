"""Paths to the files that ship with hneuro and example-robot-data."""

from __future__ import annotations

import sysconfig
from pathlib import Path

URDF_DIR = Path(__file__).resolve().parents[2] / "urdf"
TEMPLATE_URDF = URDF_DIR / "leg.urdf"
SUBJECTS_DIR = URDF_DIR / "subjects"
DEFAULT_SUBJECT = SUBJECTS_DIR / "example.toml"


def subject_path(name: str = "example") -> Path:
    """A bundled subject file by name (``example``, ``small``, ``fatigue_prone``)."""
    return SUBJECTS_DIR / f"{name}.toml"


def example_robot_data_urdf(robot: str = "human_description/robots/human.urdf") -> Path:
    """A URDF shipped by the ``example-robot-data`` wheel (installed under ``cmeel.prefix``)."""
    for key in ("purelib", "platlib"):
        root = Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "share" / "example-robot-data"
        path = root / "robots" / robot
        if path.is_file():
            return path
    raise FileNotFoundError(f"example-robot-data URDF {robot!r} not found; pip install "
                            "example-robot-data")


# The human model of example-robot-data: Y-up, X-forward (ISB), sagittal joints about Z.
HUMAN_LEFT_LEG = {
    "joints": ("left_hip_Z", "left_knee_Z", "left_ankle_Z"),
    "endpoint_frame": "left_foot",
    "endpoint_offset_m": (0.17, -0.07, 0.0),  # toe tip in the foot frame (estimate)
    "forward_axis": "x",
    "up_axis": "y",
    "joint_signs": (1.0, 1.0, -1.0),  # its ankle axis is dorsiflexion-positive
}
