"""Subject URDFs: the template specialised to one person, or a user's URDF prepared for hneuro.

Both paths edit the robot description with yourdfpy and return URDF text, so Pinocchio (numeric)
and adam (symbolic) always load exactly the same description.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import yourdfpy

from hneuro.io import anthropometry as anth
from hneuro.io.bundled import TEMPLATE_URDF
from hneuro.io.errors import ConfigError
from hneuro.io.names import SEGMENTS
from hneuro.io.subject import Subject

TEMPLATE = TEMPLATE_URDF
ENDPOINT_LINK = "hneuro_endpoint"
_NOMINAL_HEIGHT_M = 1.75  # the template's visuals are drawn for this height


def _load(path_or_text: str | Path) -> yourdfpy.URDF:
    src = io.StringIO(path_or_text) if isinstance(path_or_text, str) else str(path_or_text)
    return yourdfpy.URDF.load(src, build_scene_graph=False, load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False)


def _translation(xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


def combine_inertials(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> yourdfpy.Inertial:
    """Rigidly join bodies given as (mass [kg], COM [m] (3,), inertia about own COM (3, 3)).

    All in one link frame. Parallel-axis theorem; the result's inertia is about the joint COM,
    expressed in the link frame (origin rotation identity).
    """
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, I in parts:
        d = c - com
        inertia += I + m * (d @ d * np.eye(3) - np.outer(d, d))
    return yourdfpy.Inertial(origin=_translation(com), mass=float(mass), inertia=inertia)


def _bar_inertia(mass: float, length: float, axis: int) -> np.ndarray:
    """Uniform slender bar of ``length`` along ``axis`` (0 = x, 2 = z), about its centre."""
    I = np.full(3, mass * length**2 / 12.0)
    I[axis] = 0.0
    return np.diag(I)


def foot_geometry(subject: Subject) -> dict[str, float]:
    """Foot landmarks in the foot frame (origin at the ankle) [m]: heel and toe x, sole depth."""
    length = subject.segments["foot"].length_m
    toe_x = anth.TOE_FORWARD_FRACTION_OF_FOOT * length
    return {"heel_x": toe_x - length, "toe_x": toe_x,
            "sole_z": -anth.ANKLE_HEIGHT_FRACTION * subject.height_m, "length": length}


def _segment_parts(subject: Subject, seg: str) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Segment and exoskeleton part as rigid bodies in the segment's link frame."""
    s = subject.segments[seg]
    rho = anth.gyration_fraction(seg) * s.length_m
    i_main = s.mass_kg * rho**2 * s.inertia_scale  # the body's, not the exoskeleton part's
    exo_mass = subject.exoskeleton.mass_of(seg)
    if seg == "foot":
        g = foot_geometry(subject)
        mid_x = 0.5 * (g["heel_x"] + g["toe_x"])
        # Winter: foot COM halfway heel-to-toe; put it halfway between ankle and sole (estimate).
        com = np.array([mid_x, 0.0, 0.5 * g["sole_z"]])
        inertia = np.diag([i_main, i_main, 0.25 * i_main])
        parts = [(s.mass_kg, com, inertia)]
        if exo_mass > 0:  # foot plate of the orthosis, along the sole
            parts.append((exo_mass, np.array([mid_x, 0.0, g["sole_z"]]),
                          _bar_inertia(exo_mass, g["length"], 0)))
        return parts
    com = np.array([0.0, 0.0, -anth.com_fraction(seg) * s.length_m])
    # about y (the sagittal axis) and x: m (ρL)^2; about the long axis a tenth of it (unused
    # in the sagittal plane).
    parts = [(s.mass_kg, com, np.diag([i_main, i_main, 0.1 * i_main]))]
    if exo_mass > 0:  # an exoskeleton bar along the segment, centred at its midpoint
        parts.append((exo_mass, np.array([0.0, 0.0, -0.5 * s.length_m]),
                      _bar_inertia(exo_mass, s.length_m, 2)))
    return parts


def template_urdf(subject: Subject) -> str:
    """The subject's URDF text from the template ``urdf/leg.urdf``."""
    if subject.model is not None:
        raise ValueError("subject uses its own URDF ([model]); use prepare_urdf")
    urdf = _load(TEMPLATE)
    links = urdf.link_map
    joints = urdf.joint_map
    scale = subject.height_m / _NOMINAL_HEIGHT_M
    for seg in SEGMENTS:
        links[seg].inertial = combine_inertials(_segment_parts(subject, seg))
    for seg, child_joint in (("thigh", "knee"), ("shank", "ankle")):
        length = subject.segments[seg].length_m
        joints[child_joint].origin = _translation([0.0, 0.0, -length])
        for vis in links[seg].visuals:
            geo = vis.geometry
            if geo.cylinder is not None:
                geo.cylinder.length = length
                geo.cylinder.radius *= scale
                vis.origin = _translation([0.0, 0.0, -0.5 * length])
            elif geo.box is not None:  # exoskeleton bar: 80 % of the segment
                geo.box.size = np.array([geo.box.size[0], geo.box.size[1], 0.8 * length])
                vis.origin = _translation([0.0, vis.origin[1, 3] * scale, -0.5 * length])
    g = foot_geometry(subject)
    foot_vis = links["foot"].visuals[0]
    thickness = 0.5 * abs(g["sole_z"])
    foot_vis.geometry.box.size = np.array([g["length"], 0.09 * scale, thickness])
    foot_vis.origin = _translation([0.5 * (g["heel_x"] + g["toe_x"]), 0.0,
                                    g["sole_z"] + 0.5 * thickness])
    for joint, torque in (("hip", subject.exoskeleton.hip_motor_Nm),
                          ("knee", subject.exoskeleton.knee_motor_Nm)):
        joints[joint].limit.effort = torque
    joints["toe_joint"].origin = _translation([g["toe_x"], 0.0, g["sole_z"]])
    urdf.robot.name = f"hneuro_{_slug(subject.name)}"
    return _xml(urdf)


def prepare_urdf(
    urdf_path: str | Path,
    joints: tuple[str, str, str],
    endpoint_frame: str,
    endpoint_offset_m=(0.0, 0.0, 0.0),
    exo_masses_kg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    file_for_errors: str | Path | None = None,
    joint_signs: tuple[float, float, float] = (1.0, 1.0, 1.0),
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    length_scale: float = 1.0,
) -> str:
    """A user's URDF with an ``hneuro_endpoint`` link at the toe point and exoskeleton masses.

    The endpoint link hangs from ``endpoint_frame`` (a link name) at ``endpoint_offset_m``.
    Exoskeleton masses [kg] (thigh, shank, foot) are added as point masses at the centre of mass
    of the child link of the hip, knee and ankle joint respectively. ``joint_signs`` (±1 each)
    flips joint axes so that the model follows hneuro's convention (hip flexion, knee flexion,
    ankle plantar flexion positive), which the muscle and passive-moment models assume.

    ``mass_scale``, ``inertia_scale``, ``length_scale`` make a mismatched plant of the URDF's
    person (:func:`hneuro.io.mismatch.mismatched_subject`): see :func:`_scale_leg`. They apply
    to the URDF's own links, before the exoskeleton masses (the device) are added.
    """
    where = file_for_errors or urdf_path
    try:
        urdf = _load(Path(urdf_path))
    except Exception as exc:  # yourdfpy raises assorted parser errors for broken files
        raise ConfigError(where, "model.urdf", f"cannot parse URDF {urdf_path}: {exc}") from None
    jmap, lmap = urdf.joint_map, urdf.link_map
    for i, name in enumerate(joints):
        if name not in jmap:
            movable = [j for j, v in jmap.items() if v.type != "fixed"]
            raise ConfigError(where, f"model.joints[{i}]",
                              f"joint {name!r} not in {Path(urdf_path).name}; "
                              f"movable joints: {', '.join(movable)}")
        if jmap[name].type not in ("revolute", "continuous"):
            raise ConfigError(where, f"model.joints[{i}]",
                              f"joint {name!r} is {jmap[name].type}, must be revolute")
    if endpoint_frame not in lmap:
        raise ConfigError(where, "model.endpoint_frame",
                          f"link {endpoint_frame!r} not in {Path(urdf_path).name}")
    for name, sign in zip(joints, joint_signs, strict=True):
        if sign < 0:
            jmap[name].axis = -np.asarray(jmap[name].axis, float)
    if (mass_scale, inertia_scale, length_scale) != (1.0, 1.0, 1.0):
        _scale_leg(urdf, joints[0], mass_scale, inertia_scale, length_scale)
        endpoint_offset_m = length_scale * np.asarray(endpoint_offset_m, float)
    for name, extra in zip(joints, exo_masses_kg, strict=True):
        if extra <= 0:
            continue
        link = lmap[jmap[name].child]
        inertial = link.inertial or yourdfpy.Inertial(origin=np.eye(4), mass=0.0,
                                                      inertia=np.zeros((3, 3)))
        R = inertial.origin[:3, :3]
        I_link = R @ np.asarray(inertial.inertia) @ R.T
        com = inertial.origin[:3, 3]
        link.inertial = combine_inertials([(inertial.mass, com, I_link),
                                           (extra, com.copy(), np.zeros((3, 3)))])
    urdf.robot.links.append(yourdfpy.Link(name=ENDPOINT_LINK))
    urdf.robot.joints.append(yourdfpy.Joint(
        name=f"{ENDPOINT_LINK}_joint", type="fixed", parent=endpoint_frame, child=ENDPOINT_LINK,
        origin=_translation(endpoint_offset_m)))
    return _xml(urdf)


def _scale_leg(urdf: yourdfpy.URDF, hip_joint: str, mass_scale: float, inertia_scale: float,
               length_scale: float) -> None:
    """Rescale, in place, every link the hip joint moves (the leg below the hip).

    A similarity transform about the hip joint's frame, which stays where it is: every
    translation below it (joint origins, COM offsets, visual and collision placements and sizes)
    × length_scale; masses × mass_scale; inertias about the COM × mass_scale · length_scale² (a
    uniformly scaled body of the same density profile) × inertia_scale. This is exactly what the
    template's segment lengths, masses and inertia factors do to its links, applied to a chain
    whose links hneuro cannot name: a foreign leg's intermediate fixed links, offset axes and
    meshes scale with it, so its shape is kept. Joint axes and rotations are unchanged.
    """
    leg = {urdf.joint_map[hip_joint].child}
    grew = True
    while grew:  # the links below the hip, however the URDF orders its joints
        below = {j.child for j in urdf.robot.joints if j.parent in leg}
        grew = not below <= leg
        leg |= below
    for joint in urdf.robot.joints:
        if joint.parent in leg and joint.origin is not None:
            joint.origin = joint.origin.copy()
            joint.origin[:3, 3] *= length_scale
    k_inertia = mass_scale * length_scale**2 * inertia_scale
    for name in leg:
        link = urdf.link_map[name]
        if link.inertial is not None:
            origin = np.array(link.inertial.origin if link.inertial.origin is not None
                              else np.eye(4), float)
            origin[:3, 3] *= length_scale
            link.inertial = yourdfpy.Inertial(
                origin=origin, mass=float(link.inertial.mass) * mass_scale,
                inertia=np.asarray(link.inertial.inertia, float) * k_inertia)
        for shape in (*link.visuals, *link.collisions):
            if shape.origin is not None:
                shape.origin = shape.origin.copy()
                shape.origin[:3, 3] *= length_scale
            _scale_geometry(shape.geometry, length_scale)


def _scale_geometry(geo: yourdfpy.Geometry | None, k: float) -> None:
    """A visual or collision shape's size × k (meshes through their scale attribute)."""
    if geo is None:
        return
    if geo.box is not None:
        geo.box.size = np.asarray(geo.box.size, float) * k
    if geo.cylinder is not None:
        geo.cylinder.radius *= k
        geo.cylinder.length *= k
    if geo.sphere is not None:
        geo.sphere.radius *= k
    if geo.mesh is not None:
        geo.mesh.scale = k * (np.ones(3) if geo.mesh.scale is None
                              else np.broadcast_to(np.asarray(geo.mesh.scale, float), (3,)))


def subject_urdf(subject: Subject) -> str:
    """The URDF text a subject's leg is built from (template or own URDF)."""
    if subject.model is None:
        return template_urdf(subject)
    m = subject.model
    exo = tuple(subject.exoskeleton.mass_of(s) for s in SEGMENTS)
    return prepare_urdf(m.urdf, m.joints, m.endpoint_frame, m.endpoint_offset_m, exo,
                        file_for_errors=subject.file, joint_signs=m.joint_signs,
                        mass_scale=m.mass_scale, inertia_scale=m.inertia_scale,
                        length_scale=m.length_scale)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name) or "subject"


def _xml(urdf: yourdfpy.URDF) -> str:
    text = urdf.write_xml_string()
    return text.decode() if isinstance(text, bytes) else text
