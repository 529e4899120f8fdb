"""The 3-D scene of a run in meshcat: the leg from its URDF, the obstacle, toe paths; replay.

Scene tree (under meshcat's ``/meshcat``):

- ``leg/<link>/<i>``: the i-th URDF visual of each link (pelvis, thigh, shank, foot), posed by
  Pinocchio's forward kinematics of the same URDF;
- ``obstacle``: the obstacle as a short cylinder whose axis is the world y axis (the normal
  of the sagittal x-z plane), so it reads as a disc from the side view; an ellipse is that
  cylinder scaled along its local x and z and turned about y (:func:`obstacle_transform`);
- ``paths/desired``, ``paths/actual``, ``paths/prediction``: toe paths as lines; ``toe`` a marker.

The shank and foot main bodies are coloured by the ankle muscles' fatigue, green (fresh,
μ ≥ μ(t0)) to red (μ ≤ μ₀). Everything is in metres; the sagittal plane is y = 0, and a
sagittal point (x, z) is the world point (x, 0, z).

A session (:func:`replay_session`) plays its swings one after another on one clock: each swing's
obstacle and paths sit under ``steps/NNN`` and are visible only during that swing (an animated
``visible`` property); between two swings the leg moves in joint space from one swing's last
pose to the next one's first (the rest).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from meshcat.commands import SetAnimation

from hneuro.io.atomic import write_text_atomic
from hneuro.io.sessionfolder import SessionFolder
from hneuro.model.obstacle import ObstacleShape
from hneuro.viz.colours import (
    ACTUAL_RGB,
    DESIRED_RGB,
    OBSTACLE_RGB,
    PREDICTION_RGB,
    fatigue_rgb,
    freshness,
    rgb_hex,
)
from hneuro.viz.obstacles import obstacle_shape
from hneuro.viz.rundata import JOINTS, RunData
from hneuro.viz.sessiondata import SessionSwing, session_swings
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


def obstacle_transform(shape: ObstacleShape) -> np.ndarray:
    """The 4x4 world pose of the obstacle cylinder (radius ρ, axis its local y) [m].

    T = translation(x_c, 0, z_c) · Ry(−θ) · diag(a/ρ, 1, b/ρ): the scale stretches the
    cylinder's local x to the semi-axis a and its local z to b, then Ry(−θ) turns it. World
    (x, z) is the sagittal (x, z), and a counter-clockwise turn by θ there (x towards z) is a
    rotation by −θ about world y (Ry(φ) turns x towards −z). The identity but for the
    translation for a disc."""
    a, b = shape.semi_axes
    rho = shape.radius
    c, s = math.cos(shape.angle_rad), math.sin(shape.angle_rad)
    T = _translation([shape.center[0], 0.0, shape.center[1]])
    T[:3, :3] = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]]) @ np.diag(
        [a / rho, 1.0, b / rho])
    return T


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

    def __init__(self, vis: meshcat.Visualizer, urdf: str, obstacle: Any,
                 desired_path: np.ndarray, mu_fresh: dict[str, float], mu0: dict[str, float],
                 *, desired_line: bool = True):
        """``obstacle``: any form :func:`~hneuro.viz.obstacles.obstacle_shape` reads (None:
        none). ``desired_path`` (n, 2) [m] frames the camera and, if ``desired_line``, is drawn
        at :data:`DESIRED`."""
        self.vis = vis
        self.kin = LegKinematics(urdf)
        self.mu_fresh = dict(mu_fresh)
        self.mu0 = dict(mu0)
        vis.delete()
        for s in self.kin.shapes:
            colour = fatigue_rgb(1.0) if self.kin.path(s) in self.kin.fatigue_paths() else s.rgba
            vis[self.kin.path(s)].set_object(
                _geometry(s), mg.MeshLambertMaterial(color=rgb_hex(colour), opacity=s.rgba[3]))
        self.set_obstacle(OBSTACLE, obstacle)
        if desired_line:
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

    def set_obstacle(self, path: str, obstacle: Any) -> ObstacleShape | None:
        """Draw ``obstacle`` (any form :func:`obstacle_shape` reads) at ``path``: a cylinder of
        radius ρ posed by :func:`obstacle_transform`; None draws nothing. Returns the shape."""
        shape = obstacle_shape(obstacle)
        if shape is not None:
            self.vis[path].set_object(mg.Cylinder(OBSTACLE_DEPTH_M, shape.radius),
                                      mg.MeshLambertMaterial(color=OBSTACLE_RGB, opacity=0.6))
            self.vis[path].set_transform(obstacle_transform(shape))
        return shape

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


def _ankle_mu(run: RunData, k: int) -> dict[str, float]:
    """μ of pf and df at control step ``k`` of ``run``."""
    return {m: float(run[f"mu_{m}"][k]) for m in ("pf", "df")}


def _fresh_mu(run: RunData) -> dict[str, float]:
    return _ankle_mu(run, 0)


def _toe_path(run: RunData) -> np.ndarray:
    """The true toe path (n, 2) [m]: the plant samples if stored, else the control steps."""
    return run.toe_samples[:, 1:3] if len(run.toe_samples) else run.toe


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


def frame_rate(run: RunData) -> int:
    """Animation frames per second: 1/dt of the run's control step, so playback is real time."""
    dt = run.summary.get("dt_s")
    if not dt:
        dt = float(np.median(np.diff(run.t))) if len(run.t) > 1 else 0.02
    return max(1, int(round(1.0 / dt)))


def _add_prediction_markers(vis: meshcat.Visualizer, runs: list[RunData]) -> int:
    """One marker per horizon node under :data:`PREDICTION`; returns their number."""
    n_pred = max((len(p) for run in runs for p in run.predictions.values()), default=0)
    for i in range(n_pred):
        vis[f"{PREDICTION}/{i}"].set_object(mg.Sphere(PREDICTION_MARKER_RADIUS_M),
                                            mg.MeshLambertMaterial(color=PREDICTION_RGB))
    return n_pred


def _key_pose(anim: Animation, scene: LegScene, frame: int, q, mu: dict[str, float],
              toe=None) -> None:
    """Keyframe the leg at q [rad], its fatigue colour for ``mu`` and the toe marker at
    ``toe`` (2,) [m] (None: the toe of q's forward kinematics)."""
    with anim.at_frame(scene.vis, frame) as f:
        poses = scene.kin.poses(q)
        for path, T in poses.items():
            f[path].set_transform(T)
        colour = fatigue_rgb(freshness(mu, scene.mu_fresh, scene.mu0))
        for path in scene.kin.fatigue_paths():
            # animate the mesh's own material (the mesh sits at <path>/<object>)
            f[path + "/<object>"].set_property("material.color", "color", colour)
        p = scene._toe(poses, q) if toe is None else toe
        f[TOE].set_transform(_translation([p[0], PATH_Y_M, p[1]]))


def _key_swing(anim: Animation, scene: LegScene, run: RunData, fps: int, first_frame: int,
               n_pred: int) -> int:
    """Keyframes of every control step of ``run``, its time 0 at ``first_frame``; returns the
    frame of its last row."""
    q = run.q
    frame = first_frame
    for k in range(len(run.t)):
        frame = first_frame + int(round(run.t[k] * fps))
        _key_pose(anim, scene, frame, q[k], _ankle_mu(run, k), run.toe[k])
        pred = run.predictions.get(k)
        if pred is None or not len(pred):
            continue
        with anim.at_frame(scene.vis, frame) as f:
            for i in range(n_pred):
                # the predicted path as markers: meshcat can animate poses, not line geometry
                p = pred[min(i, len(pred) - 1)]
                f[f"{PREDICTION}/{i}"].set_transform(_translation([p[0], PATH_Y_M, p[1]]))
    return frame


def _key_rest(anim: Animation, scene: LegScene, before: RunData, after: RunData,
              first: int, last: int) -> None:
    """The rest between two swings, frames first < f < last: q and μ on straight lines from
    ``before``'s last row to ``after``'s first (every frame, so the links, interpolated one by
    one between keyframes, stay joined)."""
    q0, q1 = before.q[-1], after.q[0]
    mu0, mu1 = _ankle_mu(before, -1), _ankle_mu(after, 0)
    for frame in range(first + 1, last):
        s = (frame - first) / (last - first)
        mu = {m: (1.0 - s) * mu0[m] + s * mu1[m] for m in mu0}
        _key_pose(anim, scene, frame, (1.0 - s) * q0 + s * q1, mu)


def _key_visible(anim: Animation, vis: meshcat.Visualizer, path: str,
                 shown: list[tuple[int, int]], end: int) -> None:
    """Animate ``path``'s ``visible``: True over the frame intervals ``shown`` (inclusive,
    sorted), False elsewhere; an interval ending at ``end`` (the last frame) stays shown."""
    keys = {0: False}
    for a, b in shown:
        keys[a] = True
        if b < end:
            keys[b + 1] = False
    for frame, value in sorted(keys.items()):
        with anim.at_frame(vis, frame) as f:
            f[path].set_property("visible", "boolean", value)


def build_animation(scene: LegScene, run: RunData) -> Animation:
    """One animation frame per control step (frame rate 1/dt, so playback is real time)."""
    fps = frame_rate(run)
    anim = Animation(default_framerate=fps)
    n_pred = max((len(p) for p in run.predictions.values()), default=0)
    _key_swing(anim, scene, run, fps, 0, n_pred)
    return anim


def step_node(step: int) -> str:
    """Scene path of swing ``step``'s own obstacle and paths in a session replay."""
    return f"steps/{step:03d}"


def build_session_animation(scene: LegScene, swings: list[SessionSwing]) -> Animation:
    """The swings one after another, each at its ``start_s`` (frame rate 1/dt of the first),
    the rests between them, and each swing's :func:`step_node` shown only during its swing.
    A swing that would start before the previous one ended starts the frame after it."""
    fps = frame_rate(swings[0].run)
    anim = Animation(default_framerate=fps)
    n_pred = max((len(p) for sw in swings for p in sw.run.predictions.values()), default=0)
    spans: list[tuple[int, int]] = []
    for i, sw in enumerate(swings):
        first = int(round(sw.start_s * fps))
        if spans:
            first = max(first, spans[-1][1] + 1)
            _key_rest(anim, scene, swings[i - 1].run, sw.run, spans[-1][1], first)
        spans.append((first, _key_swing(anim, scene, sw.run, fps, first, n_pred)))
    end = spans[-1][1]
    for sw, span in zip(swings, spans, strict=True):
        _key_visible(anim, scene.vis, step_node(sw.step), [span], end)
    if n_pred:
        _key_visible(anim, scene.vis, PREDICTION, spans, end)
    return anim


class _SetAnimationLast(SetAnimation):
    """meshcat's set_animation, stored on a scene-tree node of its own instead of the root.

    The server hands its scene to the static HTML (and to a browser that connects later) by
    walking its tree depth-first from the root. An animation stored at the root therefore loaded
    before the meshes whose materials it animates: their colour tracks bound to placeholder
    groups that the meshes then replaced ("THREE.PropertyBinding: Can not bind to objectName of
    node undefined"), and the fatigue colours never moved while the poses, bound to persistent
    nodes, did. A node created after the scene sits after it in the walk. The viewer itself
    ignores the command's path."""

    __slots__ = ["path"]

    def __init__(self, animation: Animation, path: str) -> None:
        super().__init__(animation, play=True, repetitions=1)
        self.path = path

    def lower(self) -> dict:
        return {**super().lower(), "path": self.path}


def _set_animation(vis: meshcat.Visualizer, animation: Animation) -> None:
    """Play ``animation`` once, loaded after everything already in the scene."""
    vis.window.send(_SetAnimationLast(animation, vis.path.append("animation").lower()))


class _HtmlOnlyWindow:
    """A meshcat viewer window that answers in this process: the HTML export without a server.

    meshcat 0.3.2 writes its static HTML only in its server (a subprocess that binds ports and
    prints its URL). This window hands
    each command to that server's own handler (``ZMQWebSocketBridge.handle_zmq``) on a bridge
    that owns no socket or port: the same scene tree and the same HTML, with no server.
    """

    server_proc = None  # what viz.scene.stop_server looks for: nothing to stop
    web_url = None

    def __init__(self) -> None:
        from types import SimpleNamespace

        from meshcat.servers.tree import SceneTree
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        self._replies: list[bytes] = []
        bridge = object.__new__(ZMQWebSocketBridge)  # its __init__ binds ports
        bridge.tree = SceneTree()
        bridge.websocket_pool = set()  # no browser to forward the commands to
        bridge.zmq_socket = SimpleNamespace(send=self._replies.append)  # its answers
        self._bridge = bridge

    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        self._bridge.handle_zmq([data["type"].encode(), data["path"].encode(),
                                 umsgpack.packb(data)])

    def get_scene(self) -> str:
        self._bridge.handle_zmq([b"get_scene"])
        return self._replies.pop().decode("utf-8")


def _replay(build: Callable[[meshcat.Visualizer], None], html_path: str | Path | None,
            open_server: bool) -> Replay:
    """Start meshcat (``open_server``; else an in-process window), ``build`` the scene and its
    animation, write the HTML file if asked."""
    vis = meshcat.Visualizer() if open_server else meshcat.Visualizer(window=_HtmlOnlyWindow())
    try:
        build(vis)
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


def replay(run: RunData, html_path: str | Path | None = None,
           open_server: bool = True) -> Replay:
    """Animate a run in meshcat (play/pause/scrub in the viewer's Animations panel).

    With ``html_path`` also write one self-contained HTML file (viewer script and scene inline;
    opens offline from disk). ``open_server=False`` stops the server once the HTML is written.
    Returns a :class:`Replay` with the URL (while the server runs) and the HTML path.
    """
    def build(vis: meshcat.Visualizer) -> None:
        scene = LegScene(vis, run.urdf, run.obstacle_shape, run.toe_desired, _fresh_mu(run),
                         run.mu0)
        scene.set_line(ACTUAL, _toe_path(run), ACTUAL_RGB)
        _add_prediction_markers(vis, [run])
        scene.show(run.q[0], _fresh_mu(run))
        _set_animation(vis, build_animation(scene, run))

    return _replay(build, html_path, open_server)


def replay_session(session: SessionFolder, html_path: str | Path | None = None,
                   open_server: bool = True) -> Replay:
    """Animate every swing of a session folder one after another, as :func:`replay` a run.

    The leg is the first swing's ``leg.urdf``; fatigue colours run from μ at the session's
    start to μ₀. Each swing's obstacle, desired and actual toe paths sit under
    :func:`step_node` and show only during that swing. The run folders are read (and a bad
    one reported as :class:`ConfigError`) before meshcat starts."""
    swings = session_swings(session)
    first = swings[0].run
    mu0 = {k: float(v) for k, v in (session.summary.get("mu0") or first.mu0).items()}

    def build(vis: meshcat.Visualizer) -> None:
        desired = np.vstack([sw.run.toe_desired for sw in swings])
        scene = LegScene(vis, first.urdf, None, desired, _fresh_mu(first), mu0,
                         desired_line=False)
        for sw in swings:
            node = step_node(sw.step)
            scene.set_obstacle(f"{node}/{OBSTACLE}", sw.run.obstacle_shape)
            scene.set_line(f"{node}/desired", sw.run.toe_desired, DESIRED_RGB)
            scene.set_line(f"{node}/actual", _toe_path(sw.run), ACTUAL_RGB)
            vis[node].set_property("visible", sw is swings[0])
        _add_prediction_markers(vis, [sw.run for sw in swings])
        scene.show(first.q[0], _fresh_mu(first))
        _set_animation(vis, build_session_animation(scene, swings))

    return _replay(build, html_path, open_server)
