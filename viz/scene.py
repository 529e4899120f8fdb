"""The 3-D scene of a run in meshcat: the leg from its URDF, the obstacle, toe paths; replay.

Scene tree (under meshcat's ``/meshcat``):

- ``leg/<link>/<i>``: the i-th URDF visual of each link (pelvis, thigh, shank, foot), posed by
  Pinocchio's forward kinematics of the same URDF;
- ``obstacle``: the obstacle disc as a short cylinder whose axis is the world y axis (the normal
  of the sagittal x-z plane), so it reads as a disc from the side view;
- ``paths/desired``, ``paths/actual``, ``paths/prediction``: toe paths as lines; ``toe`` a marker.

The shank and foot main bodies are coloured by the ankle muscles' fatigue, green (fresh,
μ ≥ μ(t0)) to red (μ ≤ μ₀). Everything is in metres; the sagittal plane is y = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from hneuro.io.atomic import write_text_atomic
from hneuro.viz.colours import (
    ACTUAL_RGB,
    DESIRED_RGB,
    OBSTACLE_RGB,
    PREDICTION_RGB,
    fatigue_rgb,
    freshness,
    rgb_hex,
)
from hneuro.viz.rundata import JOINTS, RunData
from hneuro.viz.urdfshapes import Shape, urdf_shapes

LEG = "leg"
OBSTACLE = "obstacle"
DESIRED = "paths/desired"
ACTUAL = "paths/actual"
PREDICTION = "paths/prediction"
TOE = "toe"
FATIGUE_LINKS = ("shank", "foot")  # moved by the ankle muscles pf and df
OBSTACLE_DEPTH_M = 0.08  # extent of the obstacle cylinder along y
PATH_Y_M = -0.16  # paths drawn just in front of the obstacle (camera on -y) so they stay visible
TOE_MARKER_RADIUS_M = 0.012
PREDICTION_MARKER_RADIUS_M = 0.007

# meshcat cylinders run along their local y axis, URDF cylinders along local z: Rx(+90°) maps
# y onto z.
_CYL_URDF_FROM_MESHCAT = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _sagittal(points_xz: np.ndarray, y: float = PATH_Y_M) -> np.ndarray:
    """(n, 2) sagittal (x, z) points [m] to the (3, n) float32 array meshcat lines take."""
    p = np.asarray(points_xz, float).reshape(-1, 2)
    return np.vstack([p[:, 0], np.full(len(p), y), p[:, 1]]).astype(np.float32)


def _geometry(shape: Shape) -> mg.Geometry:
    if shape.kind == "box":
        return mg.Box(list(shape.size))
    if shape.kind == "cylinder":
        return mg.Cylinder(shape.size[1], shape.size[0])
    return mg.Sphere(shape.size[0])


@dataclass
class LegKinematics:
    """World poses of the URDF's visuals for joint angles q = (hip, knee, ankle) [rad]."""

    urdf: str
    shapes: list[Shape] = field(init=False)

    def __post_init__(self):
        self.shapes = urdf_shapes(self.urdf)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        names = list(self.model.names[1:])
        # the hneuro leg names its joints hip, knee, ankle; other URDFs: the first three joints
        chosen = list(JOINTS) if all(j in names for j in JOINTS) else names[:3]
        self._q_index = [self.model.joints[self.model.getJointId(j)].idx_q for j in chosen]
        self._frames = {s.link: self.model.getFrameId(s.link, pin.FrameType.BODY)
                        for s in self.shapes}
        # the limb itself is each link's largest visual; the smaller ones are exo bars
        self.main_shape = {}
        for s in self.shapes:
            best = self.main_shape.get(s.link)
            if best is None or s.volume > best.volume:
                self.main_shape[s.link] = s

    @staticmethod
    def path(shape: Shape) -> str:
        return f"{LEG}/{shape.link}/{shape.index}"

    def poses(self, q) -> dict[str, np.ndarray]:
        """Scene path -> 4x4 world pose [m] of every visual."""
        qf = pin.neutral(self.model)
        qf[self._q_index] = np.asarray(q, float)[:3]
        pin.framesForwardKinematics(self.model, self.data, qf)
        out = {}
        for s in self.shapes:
            T = self.data.oMf[self._frames[s.link]].homogeneous @ s.origin
            if s.kind == "cylinder":
                T = T @ _CYL_URDF_FROM_MESHCAT
            out[self.path(s)] = T
        return out

    def fatigue_paths(self) -> list[str]:
        """Scene paths of the shank's and foot's main bodies (coloured by fatigue)."""
        return [self.path(self.main_shape[link]) for link in FATIGUE_LINKS
                if link in self.main_shape]


class LegScene:
    """Builds the static scene on a meshcat Visualizer and poses it (live or per frame)."""

    def __init__(self, vis: meshcat.Visualizer, urdf: str,
                 obstacle: tuple[np.ndarray, float] | None, desired_path: np.ndarray,
                 mu_fresh: dict[str, float], mu0: dict[str, float]):
        self.vis = vis
        self.kin = LegKinematics(urdf)
        self.mu_fresh = dict(mu_fresh)
        self.mu0 = dict(mu0)
        vis.delete()
        for s in self.kin.shapes:
            colour = fatigue_rgb(1.0) if self.kin.path(s) in self.kin.fatigue_paths() else s.rgba
            vis[self.kin.path(s)].set_object(
                _geometry(s), mg.MeshLambertMaterial(color=rgb_hex(colour), opacity=s.rgba[3]))
        if obstacle is not None:
            (cx, cz), r = obstacle
            vis[OBSTACLE].set_object(mg.Cylinder(OBSTACLE_DEPTH_M, float(r)),
                                     mg.MeshLambertMaterial(color=OBSTACLE_RGB, opacity=0.6))
            vis[OBSTACLE].set_transform(_translation([cx, 0.0, cz]))
        self.set_line(DESIRED, desired_path, DESIRED_RGB)
        vis[TOE].set_object(mg.Sphere(TOE_MARKER_RADIUS_M),
                            mg.MeshLambertMaterial(color=ACTUAL_RGB))
        self._side_view(desired_path)

    def _side_view(self, desired_path: np.ndarray) -> None:
        """Camera on the -y side looking at the swing, so x runs right and z up on screen.

        meshcat's orbit controls always look at the origin, so the whole scene (the /meshcat
        root) is shifted to put the middle of the swing (hip to toe path) there."""
        p = np.vstack([np.asarray(desired_path, float).reshape(-1, 2), [[0.0, 0.0]]])
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        self.vis.set_transform(_translation([-centre[0], 0.0, -centre[1]]))
        span = float(max(hi - lo)) + 0.3
        # the camera's child "rotated" is meshcat's y-up frame: its +z is the world's -y
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [0.0, 0.0, max(0.8, 1.05 * span)])
        self.vis["/Grid"].set_property("visible", False)
        self.vis["/Axes"].set_property("visible", False)

    def set_line(self, path: str, points_xz: np.ndarray | None, colour: int) -> None:
        """A polyline through sagittal points (n, 2) [m]; None or fewer than 2 points hides it."""
        if points_xz is None or len(points_xz) < 2:
            self.vis[path].delete()
            return
        self.vis[path].set_object(mg.Line(mg.PointsGeometry(_sagittal(points_xz)),
                                          mg.LineBasicMaterial(color=colour)))

    def show(self, q, mu: dict[str, float]) -> None:
        """Pose the leg at q [rad], move the toe marker, colour shank and foot by μ."""
        poses = self.kin.poses(q)
        for path, T in poses.items():
            self.vis[path].set_transform(T)
        colour = fatigue_rgb(freshness(mu, self.mu_fresh, self.mu0))
        for path in self.kin.fatigue_paths():
            self.vis[path].set_property("color", colour + [1.0])
        toe = self._toe(poses, q)
        self.vis[TOE].set_transform(_translation([toe[0], PATH_Y_M, toe[1]]))

    def _toe(self, poses, q) -> np.ndarray:
        m, d = self.kin.model, self.kin.data
        if m.existFrame("toe"):
            p = d.oMf[m.getFrameId("toe")].translation
            return np.array([p[0], p[2]])
        return np.zeros(2)


def _fresh_mu(run: RunData) -> dict[str, float]:
    return {m: float(run[f"mu_{m}"][0]) for m in ("pf", "df")}


@dataclass
class Replay:
    """What :func:`replay` made: the server URL (None if closed) and the HTML file (if any)."""

    url: str | None
    html_path: Path | None
    visualizer: meshcat.Visualizer | None = field(default=None, repr=False)

    def close(self) -> None:
        """Stop the meshcat server this replay started."""
        if self.visualizer is not None:
            stop_server(self.visualizer)
            self.visualizer = None
            self.url = None


def stop_server(vis: meshcat.Visualizer) -> None:
    """Kill the meshcat server subprocess a Visualizer started (meshcat 0.3.2 has no close)."""
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def build_animation(scene: LegScene, run: RunData) -> Animation:
    """One animation frame per control step (frame rate 1/dt, so playback is real time)."""
    dt = run.summary.get("dt_s")
    if not dt:
        dt = float(np.median(np.diff(run.t))) if len(run.t) > 1 else 0.02
    fps = max(1, int(round(1.0 / dt)))
    anim = Animation(default_framerate=fps)
    q = run.q
    n_pred = max((len(p) for p in run.predictions.values()), default=0)
    for k in range(len(run.t)):
        frame = int(round(run.t[k] * fps))
        with anim.at_frame(scene.vis, frame) as f:
            poses = scene.kin.poses(q[k])
            for path, T in poses.items():
                f[path].set_transform(T)
            mu = {m: float(run[f"mu_{m}"][k]) for m in ("pf", "df")}
            colour = fatigue_rgb(freshness(mu, scene.mu_fresh, scene.mu0))
            for path in scene.kin.fatigue_paths():
                # animate the mesh's own material (the mesh sits at <path>/<object>)
                f[path + "/<object>"].set_property("material.color", "color", colour)
            f[TOE].set_transform(_translation([run.toe[k, 0], PATH_Y_M, run.toe[k, 1]]))
            pred = run.predictions.get(k)
            for i in range(n_pred):
                # the predicted path as markers: meshcat can animate poses, not line geometry
                if pred is not None and len(pred):
                    p = pred[min(i, len(pred) - 1)]
                    f[f"{PREDICTION}/{i}"].set_transform(_translation([p[0], PATH_Y_M, p[1]]))
    return anim


def replay(run: RunData, html_path: str | Path | None = None,
           open_server: bool = True) -> Replay:
    """Animate a run in meshcat (play/pause/scrub in the viewer's Animations panel).

    With ``html_path`` also write one self-contained HTML file (viewer script and scene inline;
    opens offline from disk). ``open_server=False`` stops the server once the HTML is written.
    Returns a :class:`Replay` with the URL (while the server runs) and the HTML path.
    """
    vis = meshcat.Visualizer()
    try:
        scene = LegScene(vis, run.urdf, run.obstacle, run.toe_desired, _fresh_mu(run), run.mu0)
        toe = run.toe_samples[:, 1:3] if len(run.toe_samples) else run.toe
        scene.set_line(ACTUAL, toe, ACTUAL_RGB)
        n_pred = max((len(p) for p in run.predictions.values()), default=0)
        for i in range(n_pred):
            vis[f"{PREDICTION}/{i}"].set_object(mg.Sphere(PREDICTION_MARKER_RADIUS_M),
                                                mg.MeshLambertMaterial(color=PREDICTION_RGB))
        scene.show(run.q[0], {m: float(run[f"mu_{m}"][0]) for m in ("pf", "df")})
        vis.set_animation(build_animation(scene, run), play=True, repetitions=1)
        out = None
        if html_path is not None:
            out = Path(html_path)
            out.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(out, vis.static_html())
    except BaseException:
        stop_server(vis)
        raise
    if not open_server:
        stop_server(vis)
        return Replay(None, out, None)
    return Replay(vis.url(), out, vis)
