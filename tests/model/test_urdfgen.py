"""Generated subject URDFs: masses, lengths and overrides take effect."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import hneuro
from hneuro.io import anthropometry as anth
from hneuro.io.subject import Exoskeleton, Segment, Subject
from hneuro.model.urdfgen import foot_geometry, template_urdf


def _joint_positions(model, data):
    pin.forwardKinematics(model, data, np.zeros(model.nq))
    return {name: data.oMi[i].translation.copy() for i, name in enumerate(model.names)}


def test_total_mass_is_segments_plus_exoskeleton(example_subject):
    leg = hneuro.Leg.from_subject(example_subject)
    seg = sum(s.mass_kg for s in example_subject.segments.values())
    exo = example_subject.exoskeleton
    expected = seg + exo.thigh_mass_kg + exo.shank_mass_kg + exo.foot_mass_kg
    assert abs(leg.total_mass - expected) < 1e-9
    assert exo.thigh_mass_kg > 0  # the example really carries an exoskeleton


def test_joint_distances_equal_segment_lengths(small_subject):
    leg = hneuro.Leg.from_subject(small_subject)
    pos = _joint_positions(leg.model, leg.data)
    segs = small_subject.segments
    assert abs(np.linalg.norm(pos["knee"] - pos["hip"]) - segs["thigh"].length_m) < 1e-12
    assert abs(np.linalg.norm(pos["ankle"] - pos["knee"]) - segs["shank"].length_m) < 1e-12
    toe = leg.fk(np.zeros(3))
    g = foot_geometry(small_subject)
    assert abs(toe[0] - g["toe_x"]) < 1e-12


def test_overrides_take_effect(small_subject):
    assert small_subject.segments["thigh"].length_m == 0.41
    default_shank = anth.segment_defaults("shank", 1.60, 55.0)
    assert small_subject.segments["shank"].length_m == default_shank[0]
    assert small_subject.muscles["ke"].tau_max_Nm == 22.0
    assert small_subject.exoskeleton.knee_motor_Nm == 30.0


def test_winter_check_figures():
    s = Subject.from_anthropometry("check", 1.75, 75.0)
    thigh = s.segments["thigh"]
    assert abs(thigh.length_m - 0.429) < 1e-3 and abs(thigh.mass_kg - 7.50) < 1e-9
    leg = hneuro.Leg(template_urdf(s))
    inertia = leg.model.inertias[1]
    assert abs(inertia.lever[2] + 0.186) < 1e-3
    assert abs(inertia.inertia[1, 1] - 0.144) < 1e-3


def test_exoskeleton_mass_moves_com_to_bar_midpoint():
    base = Subject.from_anthropometry("a", 1.75, 75.0)
    heavy = Subject(name="b", file=None, height_m=1.75, mass_kg=75.0,
                    segments={**base.segments, "thigh": Segment(0.4, 7.0)},
                    exoskeleton=Exoskeleton(thigh_mass_kg=7.0))
    leg = hneuro.Leg(template_urdf(heavy))
    # equal masses at 0.433 L and 0.5 L: combined COM at their mean
    assert abs(leg.model.inertias[1].lever[2] + 0.4 * (0.433 + 0.5) / 2) < 1e-12
    assert abs(leg.model.inertias[1].mass - 14.0) < 1e-12


def test_cli_writes_loadable_urdf(tmp_path):
    from hneuro.cli import main
    from hneuro.io.bundled import subject_path

    out = tmp_path / "leg.urdf"
    assert main(["urdf", str(subject_path("small")), "-o", str(out)]) == 0
    model = pin.buildModelFromUrdf(str(out))
    assert model.nq == 3
