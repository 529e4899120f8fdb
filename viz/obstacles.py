"""The one reading of an obstacle for every view: whatever form it comes in, an
:class:`~hneuro.model.obstacle.ObstacleShape` (a disc or an ellipse) or None (no obstacle).

Forms accepted by :func:`obstacle_shape`:

- an :class:`ObstacleShape` (``ClosedLoop.obstacle`` now) or None;
- the old ``(center (2,) [m], radius [m])`` tuple (``ClosedLoop.obstacle`` before ellipses,
  ``RunFolder.obstacle``);
- ``summary.json``'s ``"obstacle"`` entry: ``{"center_m": [x, z], "radius_m": R}`` for a disc,
  plus ``"semi_axes_m": [a, b]`` and ``"angle_rad": θ`` for an ellipse (a along x, b along z
  before a counter-clockwise rotation by θ; ``radius_m`` is then ρ = √(a b) and is not needed
  to draw it), or null;
- a whole summary dict (a mapping with an ``"obstacle"`` key): its entry, as above.

Metres and radians, sagittal (x forward, z up) hip frame, as stored.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hneuro.model.obstacle import ObstacleShape


def obstacle_shape(obstacle: Any) -> ObstacleShape | None:
    """``obstacle`` in any of the module's forms as an :class:`ObstacleShape`, or None.

    Raises ValueError (naming what is wrong) for anything else, or for a non-finite centre or
    a semi-axis ≤ 0."""
    if obstacle is None or isinstance(obstacle, ObstacleShape):
        return obstacle
    if isinstance(obstacle, Mapping):
        if "center_m" not in obstacle and "obstacle" in obstacle:  # a whole summary
            return obstacle_shape(obstacle["obstacle"])
        return _from_entry(obstacle)
    if isinstance(obstacle, tuple | list) and len(obstacle) == 2:
        center, radius = obstacle
        return ObstacleShape.disc(_pair(center, "centre"), _number(radius, "radius"))
    raise ValueError(f"not an obstacle: {obstacle!r} (expected an ObstacleShape, None, "
                     "(centre, radius) or a summary's obstacle entry)")


def _from_entry(entry: Mapping[str, Any]) -> ObstacleShape:
    if "center_m" not in entry:
        raise ValueError("the obstacle entry has no center_m")
    center = _pair(entry["center_m"], "center_m")
    axes = entry.get("semi_axes_m")
    if axes is None:
        if "radius_m" not in entry:
            raise ValueError("the obstacle entry has neither radius_m nor semi_axes_m")
        return ObstacleShape.disc(center, _number(entry["radius_m"], "radius_m"))
    angle = entry.get("angle_rad")
    return ObstacleShape(center, _pair(axes, "semi_axes_m"),
                         0.0 if angle is None else _number(angle, "angle_rad"))


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"obstacle {name} must be a number, not {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"obstacle {name} must be a number, not {value!r}") from None


def _pair(value: Any, name: str) -> tuple[float, float]:
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"obstacle {name} must be two numbers, not {value!r}") from None
    if len(items) != 2:
        raise ValueError(f"obstacle {name} must be two numbers, not {value!r}")
    return _number(items[0], name), _number(items[1], name)
