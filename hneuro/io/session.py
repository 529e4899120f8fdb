"""A walking session: how many swings, the rest between them, and each swing's obstacle and rise.

One TOML file (every key declared in :data:`hneuro.io.settings.SESSION`, ``hneuro schema
session``; unknown keys are rejected)::

    [walk]
    steps = 20                 # swings of the stimulated leg
    rest_s = 0.6               # between two swings: a and μ evolve by (3), (2)
    [walk.stance_activation]   # optional FES held during the rest, per muscle (default 0)
    pf = 0.2
    [[walk.obstacles]]         # each table applies to the listed steps (1-based; all if absent)
    steps = [2, 5]
    shape = "ellipse"          # or "disc"
    along_swing = 0.5          # where on that swing's desired path, as a fraction of its time
    below_path_m = 0.01        # centre below that path point
    semi_axes_m = [0.06, 0.025]  # ellipse: along x and z before rotation (a disc: radius_m)
    angle_deg = 0.0
    [[walk.rises]]             # stairs: from this step on, each landing is rise_m higher
    from_step = 4              # than that swing's start; a later table overrides
    rise_m = 0.05

A step no obstacle table lists has no obstacle. Without a session file (:meth:`Session.default`)
every step has the scenario's obstacle. The per-swing settings (controller, disturbance, fatigue
floors) are the scenario's. Degrees only here, at the edge; :class:`ObstacleSpec` holds radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from hneuro.io.bundled import resolve_session
from hneuro.io.errors import ConfigError
from hneuro.io.kinds import check_kind
from hneuro.io.names import FES_MUSCLES
from hneuro.io.settings import SESSION
from hneuro.io.tables import Table, read_toml


@dataclass(frozen=True)
class SessionObstacle:
    """One ``[[walk.obstacles]]`` table: where on its swing's path, and which shape (SI)."""

    steps: tuple[int, ...] | None  # None: every step
    shape: str  # "disc" | "ellipse"
    along_swing: float
    below_path_m: float
    semi_axes_m: tuple[float, float]  # a disc: (R, R)
    angle_rad: float = 0.0


@dataclass(frozen=True)
class Rise:
    """From swing ``from_step`` on, each landing is ``rise_m`` [m] higher than its start."""

    from_step: int
    rise_m: float


@dataclass(frozen=True)
class Session:
    """A validated session (``file``: where it came from, named by errors)."""

    steps: int = SESSION.default("walk.steps")
    rest_s: float = SESSION.default("walk.rest_s")
    stance_activation: dict[str, float] = field(
        default_factory=lambda: dict.fromkeys(FES_MUSCLES, 0.0))
    obstacles: tuple[SessionObstacle, ...] = ()
    rises: tuple[Rise, ...] = ()
    scenario_obstacle: bool = False  # every step has the scenario's obstacle (no file)
    file: Path | None = None

    @classmethod
    def default(cls, steps: int | None = None) -> Session:
        """No session file: ``steps`` swings (default 20), 0.6 s rests without stimulation,
        the scenario's obstacle on every swing."""
        return cls(steps=steps or SESSION.default("walk.steps"), scenario_obstacle=True)

    def obstacle_of(self, step: int) -> SessionObstacle | None:
        """The obstacle of swing ``step`` (1-based): the last table listing it, or None."""
        found = None
        for ob in self.obstacles:
            if ob.steps is None or step in ob.steps:
                found = ob
        return found

    def rise_of(self, step: int) -> float:
        """How much higher than its start swing ``step`` lands [m] (0: level)."""
        rise = 0.0
        for r in self.rises:
            if step >= r.from_step:
                rise = r.rise_m
        return rise


def load_session(path: str | Path, *, steps: int | None = None) -> Session:
    """Read and validate a session file, by path or bundled name. Step numbers are checked
    against the file's ``walk.steps``; ``steps`` (the command line's ``--steps``) then says how
    many swings to walk: fewer walks the first of them, more walks on past the tables."""
    path = resolve_session(path)
    data = read_toml(path)
    check_kind(data, path, "session")
    root = Table(data, path, schema=SESSION)
    walk = root.sub("walk")
    n = walk.get("steps")
    rest = walk.get("rest_s")
    stance_tab = walk.sub("stance_activation")
    stance = {m: stance_tab.get(m) for m in FES_MUSCLES}
    stance_tab.done()
    obstacles = tuple(_obstacle(t, n) for t in _array(walk, "obstacles", path))
    rises = []
    for t in _array(walk, "rises", path):
        start = t.get("from_step")
        if start > n:
            raise t.error("from_step", f"is step {start}, but the session has {n} steps")
        rises.append(Rise(start, t.get("rise_m")))
        t.done()
    walk.done()
    root.done()
    return Session(steps=n if steps is None else steps, rest_s=rest, stance_activation=stance,
                   obstacles=obstacles, rises=tuple(rises), file=path)


def _array(parent: Table, name: str, path: Path) -> list[Table]:
    """The tables of the array ``[[parent.name]]``, each with its 1-based index in its path."""
    if not parent.has(name):
        return []
    raw = parent.raw(name)
    if not isinstance(raw, list):
        raise ConfigError(path, parent.key(name), f"must be an array of tables "
                          f"([[{parent.key(name)}]]), got {type(raw).__name__}")
    return [Table(item, path, f"{parent.key(name)}[{i + 1}]", SESSION)
            for i, item in enumerate(raw)]


def _obstacle(t: Table, n_steps: int) -> SessionObstacle:
    steps = t.get("steps")
    if steps is not None and max(steps) > n_steps:
        raise t.error("steps", f"lists step {max(steps)}, but the session has {n_steps} steps")
    shape = t.get("shape")
    if shape == "ellipse":
        if t.has("radius_m"):
            raise t.error("radius_m", "is for a disc; an ellipse gives semi_axes_m")
        axes = t.get("semi_axes_m", required=True)
        angle = math.radians(t.get("angle_deg"))
    else:
        for key in ("semi_axes_m", "angle_deg"):
            if t.has(key):
                raise t.error(key, 'is for an ellipse (shape = "ellipse"); a disc gives '
                              'radius_m')
        r = t.get("radius_m")
        axes, angle = (r, r), 0.0
    below = t.get("below_path_m")
    out = SessionObstacle(steps=None if steps is None else tuple(steps), shape=shape,
                          along_swing=t.get("along_swing"),
                          below_path_m=0.5 * axes[1] if below is None else below,
                          semi_axes_m=(float(axes[0]), float(axes[1])), angle_rad=angle)
    t.done()
    return out
