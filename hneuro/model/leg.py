"""The leg's rigid-body model: Pinocchio (numeric) and its casadi twin (symbolic), one URDF.

Pinocchio gives M, the bias h = C(q, v) v + G(q), the toe's kinematics and forward dynamics for the
plant. The MPC needs the same quantities as casadi expressions. PyPI's Pinocchio wheels ship no
``pinocchio.casadi``, so the twin comes from ``pinocchio.casadi`` where it is importable and from
adam (``adam-robotics[casadi]``) otherwise; both read the very same URDF text and a test holds the
twin against Pinocchio to 1e-9. Nothing here is hand-derived.

The sagittal plane is spanned by the world's ``forward_axis`` and ``up_axis``; gravity is
-9.81 m/s² along ``up_axis``. The endpoint z = (forward, up) position of the toe point [m], and J is
the matching 2x3 block of the frame's linear Jacobian in the world-aligned frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import casadi as cs
import numpy as np
import pinocchio as pin
from adam.casadi.casadi_like import SpatialMath
from adam.core import RBDAlgorithms
from adam.model import Inertia, Inertial, Model, Pose
from adam.model.std_factories.std_model import URDFModelFactory

from hneuro.io.errors import ConfigError
from hneuro.io.subject import Subject
from hneuro.model.urdfgen import ENDPOINT_LINK, prepare_urdf, subject_urdf

GRAVITY = 9.81  # m/s², everywhere (adam's default is 9.80665)
TEMPLATE_JOINTS = ("hip", "knee", "ankle")
TEMPLATE_ENDPOINT = "toe"


def _axis_vector(name: str) -> np.ndarray:
    v = np.zeros(3)
    v["xyz".index(name[-1])] = -1.0 if name.startswith("-") else 1.0
    return v


class Leg:
    """A three-joint sagittal leg (hip, knee, ankle) with a toe endpoint.

    Like Pinocchio's Model/Data: ``model`` is the immutable description, ``data`` the reusable
    workspace the numeric methods write into. All angles [rad], velocities [rad/s], torques [N·m].
    """

    def __init__(
        self,
        urdf_text: str,
        joints: tuple[str, str, str] = TEMPLATE_JOINTS,
        endpoint_frame: str = TEMPLATE_ENDPOINT,
        forward_axis: str = "x",
        up_axis: str = "z",
        name: str = "leg",
        source: str | Path | None = None,
    ):
        self.urdf = urdf_text
        self.joint_names = tuple(joints)
        self.endpoint_frame = endpoint_frame
        self.name = name
        self.forward = _axis_vector(forward_axis)
        self.up = _axis_vector(up_axis)
        self.plane = np.vstack([self.forward, self.up])  # world (3,) -> sagittal (2,)
        self.gravity = -GRAVITY * self.up
        self.model = self._reduced_model(source)
        self.model.gravity.linear = self.gravity
        self.data = self.model.createData()
        if not self.model.existFrame(endpoint_frame):
            raise ConfigError(source, "model.endpoint_frame",
                              f"frame {endpoint_frame!r} not in the model")
        self.frame_id = self.model.getFrameId(endpoint_frame)
        self._forward_axis, self._up_axis = forward_axis, up_axis

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_subject(cls, subject: Subject) -> Leg:
        """The leg of a subject: the template URDF specialised, or the subject's own URDF."""
        text = subject_urdf(subject)
        if subject.model is None:
            return cls(text, name=subject.name, source=subject.file)
        m = subject.model
        return cls(text, m.joints, ENDPOINT_LINK, m.forward_axis, m.up_axis,
                   name=subject.name, source=subject.file)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        joints: list[str] | tuple[str, str, str],
        endpoint_frame: str,
        endpoint_offset_m=(0.0, 0.0, 0.0),
        forward_axis: str = "x",
        up_axis: str = "z",
        exo_masses_kg: tuple[float, float, float] = (0.0, 0.0, 0.0),
        joint_signs: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> Leg:
        """A leg from any URDF: the named hip, knee, ankle joints move; all others lock at zero.

        ``endpoint_frame`` is a link; the toe point sits at ``endpoint_offset_m`` [m] in it.
        ``joint_signs`` flips joint axes into hneuro's sign convention (docs/subject.md).
        """
        if len(joints) != 3:
            raise ConfigError(path, "joints", f"need hip, knee, ankle (3 names), got {joints!r}")
        text = prepare_urdf(path, tuple(joints), endpoint_frame, endpoint_offset_m, exo_masses_kg,
                            joint_signs=tuple(joint_signs))
        return cls(text, tuple(joints), ENDPOINT_LINK, forward_axis, up_axis,
                   name=Path(path).stem, source=path)

    def _reduced_model(self, source) -> pin.Model:
        full = pin.buildModelFromXML(self.urdf)
        missing = [j for j in self.joint_names if not full.existJointName(j)]
        if missing:
            raise ConfigError(source, "model.joints", f"joints not in the URDF: {missing}")
        keep = {full.getJointId(j) for j in self.joint_names}
        lock = [i for i in range(1, full.njoints) if i not in keep]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        if tuple(model.names[1:]) != self.joint_names or model.nq != 3 or model.nv != 3:
            raise ConfigError(source, "model.joints",
                              f"must be three revolute joints along one chain, hip to ankle; "
                              f"the reduced model has {list(model.names[1:])}")
        return model

    # ------------------------------------------------------------------ numeric (Pinocchio)
    def M(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q) (3x3) [kg·m²]."""
        Mq = pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(Mq) + np.triu(Mq, 1).T  # crba fills only the upper triangle

    def h(self, q, v) -> np.ndarray:
        """Bias torque h(q, v) = C(q, v) v + G(q) (3,) [N·m]."""
        return pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(v, float),
                        np.zeros(3)).copy()

    def fk(self, q) -> np.ndarray:
        """Toe position in the sagittal plane, (forward, up) [m]."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.plane @ self.data.oMf[self.frame_id].translation

    def J(self, q) -> np.ndarray:
        """Toe Jacobian in the sagittal plane, dz/dq (2x3) [m/rad]."""
        Jf = pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), self.frame_id,
                                      pin.LOCAL_WORLD_ALIGNED)
        return self.plane @ Jf[:3]

    def Jdot_v(self, q, v) -> np.ndarray:
        """J̇(q, v) v (2,) [m/s²]: the toe's acceleration at zero joint acceleration."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, float), np.asarray(v, float),
                              np.zeros(3))
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.frame_id,
                                                pin.LOCAL_WORLD_ALIGNED)
        return self.plane @ acc.linear

    def forward_dynamics(self, q, v, tau) -> np.ndarray:
        """q̈ from M q̈ + h = tau (Pinocchio ABA) [rad/s²]."""
        return pin.aba(self.model, self.data, q, v, tau)

    def energy(self, q, v) -> float:
        """Kinetic plus potential energy [J] (potential zero at the hip height)."""
        kin = pin.computeKineticEnergy(self.model, self.data, q, v)
        pot = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kin + pot)

    def moved_link(self, joint: int) -> str:
        """The URDF link that joint ``joint`` (1: hip, 2: knee, 3: ankle) moves."""
        frames = self.model.frames
        for f in frames:
            if (f.type == pin.FrameType.BODY and f.parentJoint == joint
                    and frames[f.parentFrame].type == pin.FrameType.JOINT):
                return f.name
        return self.joint_names[joint - 1]

    @property
    def total_mass(self) -> float:
        """Mass of the moving segments [kg]."""
        return float(sum(self.model.inertias[i].mass for i in range(1, self.model.njoints)))

    def summary(self) -> str:
        """A few human-readable lines describing the model."""
        q0 = np.zeros(3)
        lines = [f"leg {self.name!r}: joints {', '.join(self.joint_names)}; endpoint "
                 f"{self.endpoint_frame!r}; moving mass {self.total_mass:.3f} kg",
                 f"  toe at q = 0: ({self.fk(q0)[0]:+.4f}, {self.fk(q0)[1]:+.4f}) m "
                 f"(forward, up); gravity {GRAVITY} m/s² along -{self._up_axis}"]
        for i, name in enumerate(self.joint_names, start=1):
            inertia = self.model.inertias[i]
            # The body a joint moves is its child link (the thigh for the hip), with every
            # locked link below it folded in.
            lines.append(f"  {self.moved_link(i):>6} (moved by the {name}): mass "
                         f"{inertia.mass:7.3f} kg, centre of mass "
                         f"{np.array2string(inertia.lever, precision=4)} m in the joint's frame")
        return "\n".join(lines)

    # ------------------------------------------------------------------ symbolic (casadi)
    @functools.cached_property
    def _parametric(self) -> tuple[RigidBodyNumbers, dict[str, cs.Function]]:
        q, v = cs.SX.sym("q", 3), cs.SX.sym("v", 3)
        numbers, theta, (M, h, p, Jlin, Jdv) = _symbolic(self, q, v)
        P = cs.DM(self.plane)
        fns = {
            "M": cs.Function("M", [q, theta], [M], ["q", "theta"], ["M"]),
            "h": cs.Function("h", [q, v, theta], [h], ["q", "v", "theta"], ["h"]),
            "fk": cs.Function("fk", [q, theta], [P @ p], ["q", "theta"], ["z"]),
            "J": cs.Function("J", [q, theta], [P @ Jlin], ["q", "theta"], ["J"]),
            "Jdot_v": cs.Function("Jdot_v", [q, v, theta], [P @ Jdv], ["q", "v", "theta"],
                                  ["Jdot_v"]),
        }
        return numbers, fns

    @property
    def numbers(self) -> RigidBodyNumbers:
        """The rigid-body numbers of this leg's URDF (masses, centres of mass, inertias, joint
        placements) in the order the parametric Functions take them."""
        return self._parametric[0]

    def casadi_parametric(self) -> dict[str, cs.Function]:
        """casadi Functions ``M``, ``h``, ``fk``, ``J``, ``Jdot_v`` with the rigid-body numbers
        θ (:attr:`numbers`) as their last input: the same graph for every leg of one structure
        (URDF topology, joint axes and orientations), so one compiled derivative serves all."""
        return self._parametric[1]

    @functools.cached_property
    def _casadi(self) -> dict[str, cs.Function]:
        theta = cs.DM(self.numbers.values)
        q, v = cs.SX.sym("q", 3), cs.SX.sym("v", 3)
        fns = self.casadi_parametric()
        return {
            "M": cs.Function("M", [q], [fns["M"](q, theta)], ["q"], ["M"]),
            "h": cs.Function("h", [q, v], [fns["h"](q, v, theta)], ["q", "v"], ["h"]),
            "fk": cs.Function("fk", [q], [fns["fk"](q, theta)], ["q"], ["z"]),
            "J": cs.Function("J", [q], [fns["J"](q, theta)], ["q"], ["J"]),
            "Jdot_v": cs.Function("Jdot_v", [q, v], [fns["Jdot_v"](q, v, theta)], ["q", "v"],
                                  ["Jdot_v"]),
        }

    def casadi(self) -> dict[str, cs.Function]:
        """casadi Functions ``M``, ``h``, ``fk``, ``J``, ``Jdot_v``, same signatures as the numeric
        methods: the parametric ones at this leg's own numbers. Built once per leg."""
        return self._casadi

    @property
    def casadi_backend(self) -> str:
        return "adam"


@dataclass(frozen=True)
class RigidBodyNumbers:
    """The numbers of a URDF that the rigid-body Functions take as inputs: per joint its
    origin's translation [m], per link with an inertial its mass [kg], centre of mass [m] and
    rotational inertia about it (ixx, ixy, ixz, iyy, iyz, izz) [kg·m²]. Orientations, axes and
    the tree are structure: they stay constants of the graph."""

    names: tuple[str, ...]
    values: np.ndarray


class _SymbolicNumbers(URDFModelFactory):
    """adam's URDF factory with every number :class:`RigidBodyNumbers` lists replaced by a
    casadi symbol, so adam's algorithms build graphs in them (θ: the symbols in the order
    adam asked for them)."""

    def __init__(self, urdf_text: str):
        self.symbols: list[cs.SX] = []
        self.names: list[str] = []
        self.values: list[float] = []
        super().__init__(urdf_text, SpatialMath())

    def _take(self, prefix: str, labels: tuple[str, ...], values) -> cs.SX:
        """The symbols of ``values``, except that a number exactly 0 stays the constant 0.

        Zeros are structure (a sagittal template has no off-axis offsets and no products of
        inertia): folded, they keep Ipopt's exact Hessian as small as with constant numbers;
        a leg with another zero pattern has other C, so it is compiled on its own."""
        new = []
        for label, x in zip(labels, values, strict=True):
            self.names.append(f"{prefix}.{label}")
            self.values.append(float(x))
            sym = cs.SX.sym(f"theta_{len(self.symbols)}")
            self.symbols.append(sym)
            new.append(sym if float(x) != 0.0 else cs.SX(0.0))
        return cs.vertcat(*new)

    @property
    def theta(self) -> cs.SX:
        return cs.vertcat(*self.symbols)

    def build_joint(self, joint):
        j = super().build_joint(joint)
        xyz = self._take(f"joint.{joint.name}.origin", ("x", "y", "z"), joint.origin.xyz)
        j.origin = Pose.build(xyz=xyz, rpy=joint.origin.rpy, math=self.math)
        return j

    def build_link(self, link):
        lk = super().build_link(link)
        inertial = link.inertial
        if inertial is None:
            return lk
        i = inertial.inertia
        t = self._take(f"link.{link.name}", _INERTIAL_LABELS,
                       [inertial.mass, *inertial.origin.xyz, i.ixx, i.ixy, i.ixz, i.iyy, i.iyz,
                        i.izz])
        m = self.math
        lk.inertial = Inertial(
            mass=m.asarray(t[0]),
            inertia=Inertia.build(ixx=t[4], ixy=t[5], ixz=t[6], iyy=t[7], iyz=t[8], izz=t[9],
                                  math=m),
            origin=Pose.build(xyz=t[1:4], rpy=inertial.origin.rpy, math=m))
        return lk


_INERTIAL_LABELS = ("mass", "com_x", "com_y", "com_z", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _symbolic(leg: Leg, q, v):
    """(numbers, θ, (M, h, toe position, its linear Jacobian, J̇ v)) of ``leg`` in θ (adam).

    adam is floating-base only: identity base, zero base velocity, the joint block taken."""
    factory = _SymbolicNumbers(leg.urdf)
    model = Model.build(factory=factory, joints_name_list=list(leg.joint_names))
    rbd = RBDAlgorithms(model=model, math=factory.math)
    H, vb = cs.SX.eye(4), cs.SX.zeros(6)
    g = cs.DM(np.concatenate([leg.gravity, np.zeros(3)]))
    M = rbd.crba(H, q)[0].array[6:, 6:]
    h = rbd.rnea(H, q, vb, v, g).array[6:]
    frame = leg.endpoint_frame
    p = rbd.forward_kinematics(frame, H, q).array[:3, 3]
    Jlin = rbd.jacobian(frame, H, q).array[:3, 6:]
    Jdv = rbd.jacobian_dot(frame, H, q, vb, v).array[:3, 6:] @ v
    numbers = RigidBodyNumbers(tuple(factory.names), np.array(factory.values))
    return numbers, factory.theta, (M, h, p, Jlin, Jdv)
