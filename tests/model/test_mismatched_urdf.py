"""A mismatched plant's model: its URDF's masses, lengths and inertias, and its passive torque."""

from __future__ import annotations

import io
from dataclasses import replace

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

import hneuro
from hneuro.io.bundled import HUMAN_LEFT_LEG, example_robot_data_urdf
from hneuro.io.mismatch import Mismatch, mismatched_subject
from hneuro.io.names import SEGMENTS
from hneuro.io.subject import Exoskeleton, Passive, UrdfSource
from hneuro.model.muscles import passive_torque
from hneuro.model.urdfgen import subject_urdf

BODY = Mismatch(mass_scale=1.15, inertia_scale=1.3, length_scale=1.1)
JOINT_OF = {"thigh": 1, "shank": 2, "foot": 3}  # Pinocchio joint whose body is the segment


def _bodies(subject) -> tuple[hneuro.Leg, list[pin.Inertia]]:
    leg = hneuro.Leg.from_subject(subject)
    return leg, [leg.model.inertias[i] for i in range(1, 4)]


def _parse(text: str) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(io.BytesIO(text.encode()), build_scene_graph=False,
                              load_meshes=False, build_collision_scene_graph=False,
                              load_collision_meshes=False)


def _hip(leg: hneuro.Leg, q: np.ndarray) -> np.ndarray:
    """The hip joint centre (forward, up) [m] in the world frame."""
    pin.forwardKinematics(leg.model, leg.data, q)
    return leg.plane @ leg.data.oMi[1].translation


def test_template_links_scale_by_mass_length_and_inertia(example_subject):
    """No exoskeleton: each link is the body segment alone, so every number scales exactly."""
    bare = replace(example_subject, exoskeleton=Exoskeleton())
    leg0, b0 = _bodies(bare)
    leg1, b1 = _bodies(mismatched_subject(bare, BODY))
    for seg in SEGMENTS:
        i = JOINT_OF[seg] - 1
        assert b1[i].mass == pytest.approx(1.15 * b0[i].mass, rel=1e-12)
        assert b1[i].lever == pytest.approx(1.1 * b0[i].lever, rel=1e-12, abs=1e-15)
        # about the COM: m (ρ L)² × inertia_scale → 1.15 · 1.1² · 1.3
        assert b1[i].inertia == pytest.approx(1.15 * 1.21 * 1.3 * b0[i].inertia, rel=1e-12)
    for j in (2, 3):  # joint origins: the segment lengths
        assert leg1.model.jointPlacements[j].translation == pytest.approx(
            1.1 * leg0.model.jointPlacements[j].translation, rel=1e-12, abs=1e-15)
    q = np.radians([20.0, 45.0, -10.0])
    assert leg1.fk(q) == pytest.approx(1.1 * leg0.fk(q), rel=1e-12)  # the whole leg, toe too


def test_the_exoskeleton_is_not_scaled(example_subject):
    """With its bars on: the link masses grow by 15 % of the body's part only."""
    s = example_subject
    _, b0 = _bodies(s)
    _, b1 = _bodies(mismatched_subject(s, Mismatch(mass_scale=1.15)))
    for seg in SEGMENTS:
        i = JOINT_OF[seg] - 1
        body = s.segments[seg].mass_kg
        assert b1[i].mass - b0[i].mass == pytest.approx(0.15 * body, rel=1e-12)
        assert s.exoskeleton.mass_of(seg) > 0


def test_inertia_scale_alone_changes_only_inertias(example_subject):
    a, b = (_parse(subject_urdf(x)) for x in (example_subject, mismatched_subject(
        example_subject, Mismatch(inertia_scale=1.3))))
    origins = [[j.origin.tolist() for j in u.robot.joints] for u in (a, b)]
    assert origins[0] == origins[1]
    for seg in SEGMENTS:
        la, lb = a.link_map[seg].inertial, b.link_map[seg].inertial
        assert lb.mass == la.mass and np.array_equal(lb.origin, la.origin)
        assert not np.allclose(lb.inertia, la.inertia)  # body 30 % more, exoskeleton bar same
        assert np.all(np.diag(lb.inertia) > np.diag(la.inertia))


def test_a_foreign_urdf_leg_scales_as_a_similar_body(tmp_path):
    """[model]: every link below the hip scales (masses, COM offsets, inertias, joint origins,
    the endpoint offset); the hip stays where the URDF puts it."""
    cfg = HUMAN_LEFT_LEG
    subject = hneuro.Subject(name="erd", file=None, height_m=None, mass_kg=None,
                             model=UrdfSource(example_robot_data_urdf(), tuple(cfg["joints"]),
                                              cfg["endpoint_frame"],
                                              tuple(cfg["endpoint_offset_m"]),
                                              cfg["forward_axis"], cfg["up_axis"],
                                              tuple(cfg["joint_signs"])))
    k = Mismatch(mass_scale=1.2, length_scale=1.1)  # inertia_scale 1: composite bodies exact
    leg0, b0 = _bodies(subject)
    leg1, b1 = _bodies(mismatched_subject(subject, k))
    for i in range(3):
        assert b1[i].mass == pytest.approx(1.2 * b0[i].mass, rel=1e-12)
        assert b1[i].lever == pytest.approx(1.1 * b0[i].lever, rel=1e-9, abs=1e-12)
        assert b1[i].inertia == pytest.approx(1.2 * 1.21 * b0[i].inertia, rel=1e-9, abs=1e-12)
    q = np.radians([25.0, 40.0, -15.0])
    hip = [_hip(leg, q) for leg in (leg0, leg1)]
    assert hip[1] == pytest.approx(hip[0], abs=1e-12)
    assert leg1.fk(q) - hip[1] == pytest.approx(1.1 * (leg0.fk(q) - hip[0]), rel=1e-9)


def test_passive_scale_multiplies_the_whole_passive_torque():
    q, v = cs.DM([0.3, 0.9, -0.2]), cs.DM([1.0, -2.0, 0.5])
    F = passive_torque(q, v, Passive()).full().ravel()
    F7 = passive_torque(q, v, Passive(scale=0.7)).full().ravel()
    assert F7 == pytest.approx(0.7 * F, rel=1e-14) and np.all(np.abs(F) > 0.1)
    assert not passive_torque(q, v, Passive(scale=0.7, enabled=False)).full().any()
