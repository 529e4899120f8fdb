"""A live meshcat view of the closed loop, updated after every control step.

``view = LiveView(loop); print(view.url); loop.run(on_step=view.update)`` shows the leg, the
obstacle (a disc, an ellipse, or none), the desired toe path, the toe path so far and the
MPC's predicted toe path.
"""

from __future__ import annotations

import sys

import numpy as np

from hneuro.model.layout import Q
from hneuro.viz.colours import ACTUAL_RGB, PREDICTION_RGB
from hneuro.viz.obstacles import obstacle_shape
from hneuro.viz.scene import ACTUAL, OBSTACLE, PREDICTION, LegScene, stop_server
from hneuro.viz.server import start_visualizer

MU_SLICE = slice(12, 16)  # state = [q(3), dq(3), a(6), mu(kf, ke, pf, df)]
FES_MUSCLES = ("kf", "ke", "pf", "df")


class LiveView:
    """Meshcat scene of a :class:`hneuro.sim.closedloop.ClosedLoop`; call :meth:`update` per step.

    Starts a meshcat server on localhost (``port=None``: meshcat picks one from 7000; a busy
    requested port is replaced by a free one, reported in :attr:`note` and on stderr)."""

    def __init__(self, loop, port: int | None = None):
        self.vis, self.note = start_visualizer(port)
        if self.note:
            print(f"hneuro.viz: {self.note}", file=sys.stderr)
        try:
            fat = loop.scenario.fatigue
            mu_fresh = {m: float(fat.mu_initial[m]) for m in ("pf", "df")}
            # loop.obstacle: an ObstacleShape or None (before ellipses, a (centre, radius))
            self.scene = LegScene(self.vis, loop.system.leg.urdf, obstacle_shape(loop.obstacle),
                                  np.asarray(loop.controller.grid.z), mu_fresh, dict(fat.mu0))
            self.scene.show(loop.initial_state()[Q], mu_fresh)
        except BaseException:
            stop_server(self.vis)
            raise
        self._leg = loop.system.leg
        self._toe: list[np.ndarray] = []

    @property
    def url(self) -> str:
        """The viewer's web address (http://127.0.0.1:PORT/static/)."""
        return self.vis.url()

    def update(self, k: int, state, decision=None, toe_prediction=None) -> None:
        """Show step ``k``: pose from ``state`` (16,), fatigue colour, toe trail, prediction.

        ``toe_prediction`` is the MPC's predicted toe path (N+1, 2) [m] or None (no solution)."""
        s = np.asarray(state, float)
        mu = dict(zip(FES_MUSCLES, s[MU_SLICE], strict=True))
        self.scene.show(s[Q], mu)
        if k == 0:
            self._toe.clear()
        self._toe.append(np.asarray(self._leg.fk(s[Q]), float))
        self.scene.set_line(ACTUAL, np.array(self._toe), ACTUAL_RGB)
        pred = None if toe_prediction is None else np.asarray(toe_prediction, float)
        self.scene.set_line(PREDICTION, pred, PREDICTION_RGB)

    def set_obstacle(self, obstacle) -> None:
        """Show another obstacle (any form :func:`obstacle_shape` reads; None: none), e.g. after
        ``loop.set_obstacle`` between the swings of a session."""
        self.scene.vis[OBSTACLE].delete()
        self.scene.set_obstacle(OBSTACLE, obstacle)

    def close(self) -> None:
        """Stop the meshcat server."""
        stop_server(self.vis)
