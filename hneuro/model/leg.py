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
from pathlib import Path

import casadi as cs
import numpy as np
import pinocchio as pin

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
        ``joint_signs`` flips joint axes into hneuro's sign convention (see README).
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
            lines.append(f"  {name:>6}: body mass {inertia.mass:7.3f} kg, COM "
                         f"{np.array2string(inertia.lever, precision=4)} m")
        return "\n".join(lines)

    # ------------------------------------------------------------------ symbolic (casadi)
    @functools.cached_property
    def _casadi(self) -> dict[str, cs.Function]:
        q = cs.SX.sym("q", 3)
        v = cs.SX.sym("v", 3)
        M, h, p, Jlin, Jdv = self._symbolic(q, v)
        P = cs.DM(self.plane)
        return {
            "M": cs.Function("M", [q], [M], ["q"], ["M"]),
            "h": cs.Function("h", [q, v], [h], ["q", "v"], ["h"]),
            "fk": cs.Function("fk", [q], [P @ p], ["q"], ["z"]),
            "J": cs.Function("J", [q], [P @ Jlin], ["q"], ["J"]),
            "Jdot_v": cs.Function("Jdot_v", [q, v], [P @ Jdv], ["q", "v"], ["Jdot_v"]),
        }

    def casadi(self) -> dict[str, cs.Function]:
        """casadi Functions ``M``, ``h``, ``fk``, ``J``, ``Jdot_v``, same signatures as the numeric
        methods. Built once per leg."""
        return self._casadi

    @property
    def casadi_backend(self) -> str:
        return "pinocchio.casadi" if _cpin() is not None else "adam"

    def _symbolic(self, q, v):
        cpin = _cpin()
        if cpin is not None:  # conda builds of Pinocchio carry the casadi module
            cmodel = cpin.Model(self.model)
            cdata = cmodel.createData()
            M = cpin.crba(cmodel, cdata, q)
            M = cs.triu(M) + cs.triu(M, False).T
            h = cpin.rnea(cmodel, cdata, q, v, cs.SX.zeros(3))
            cpin.forwardKinematics(cmodel, cdata, q, v, cs.SX.zeros(3))
            cpin.updateFramePlacements(cmodel, cdata)
            p = cdata.oMf[self.frame_id].translation
            Jlin = cpin.computeFrameJacobian(cmodel, cdata, q, self.frame_id,
                                             pin.LOCAL_WORLD_ALIGNED)[:3, :]
            Jdv = cpin.getFrameClassicalAcceleration(cmodel, cdata, self.frame_id,
                                                     pin.LOCAL_WORLD_ALIGNED).linear
            return M, h, p, Jlin, Jdv
        from adam.casadi import KinDynComputations

        kd = KinDynComputations(self.urdf, list(self.joint_names),
                                gravity=np.concatenate([self.gravity, np.zeros(3)]))
        # adam is floating-base only: identity base, zero base velocity, take the joint block.
        H = cs.SX.eye(4)
        vb = cs.SX.zeros(6)
        M = kd.mass_matrix(H, q)[6:, 6:]
        h = kd.bias_force(H, q, vb, v)[6:]
        p = kd.forward_kinematics(self.endpoint_frame, H, q)[:3, 3]
        Jlin = kd.jacobian(self.endpoint_frame, H, q)[:3, 6:]
        Jdv = kd.jacobian_dot(self.endpoint_frame, H, q, vb, v)[:3, 6:] @ v
        return M, h, p, Jlin, Jdv


def _cpin():
    try:
        import pinocchio.casadi as cpin
    except ImportError:
        return None
    return cpin

