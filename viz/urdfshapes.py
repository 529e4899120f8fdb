"""The visual primitives of a URDF (boxes, cylinders, spheres), read with the standard library.

The run folder's ``leg.urdf`` uses primitive geometry only, so the scene needs no mesh loader.
Poses are 4x4 homogeneous matrices [m]; sizes are in metres.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from hneuro.io.errors import ConfigError

DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class Shape:
    """One ``<visual>`` of a link: ``kind`` box|cylinder|sphere, ``size`` as the URDF gives it
    (box: x, y, z lengths; cylinder: radius, length along the local z axis; sphere: radius),
    ``origin`` its pose in the link frame, ``rgba`` its colour (0-1)."""

    link: str
    index: int  # position among the link's visuals
    kind: str
    size: tuple[float, ...]
    origin: np.ndarray
    rgba: tuple[float, float, float, float]

    @property
    def volume(self) -> float:
        """Volume [m³], used to pick a link's main body (the limb, not the exo bar)."""
        if self.kind == "box":
            return float(np.prod(self.size))
        if self.kind == "cylinder":
            return float(np.pi * self.size[0] ** 2 * self.size[1])
        return float(4.0 / 3.0 * np.pi * self.size[0] ** 3)


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    if text is None:
        return [default] * n
    values = [float(v) for v in text.split()]
    if len(values) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return values


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw [rad] as a 3x3 rotation, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _origin(elem: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if elem is not None:
        T[:3, :3] = rpy_matrix(*_floats(elem.get("rpy"), 3))
        T[:3, 3] = _floats(elem.get("xyz"), 3)
    return T


def _rgba(material: ET.Element | None, named: dict[str, tuple]) -> tuple:
    if material is None:
        return DEFAULT_RGBA
    colour = material.find("color")
    if colour is not None and colour.get("rgba"):
        return tuple(_floats(colour.get("rgba"), 4))
    return named.get(material.get("name", ""), DEFAULT_RGBA)


def urdf_shapes(urdf_text: str, source: str | None = None) -> list[Shape]:
    """All primitive visuals of the URDF; meshes are skipped (the leg URDF has none)."""
    try:
        root = ET.fromstring(urdf_text)
        named = {}
        for m in root.findall("material"):
            c = m.find("color")
            if c is not None and c.get("rgba"):
                named[m.get("name", "")] = tuple(_floats(c.get("rgba"), 4))
        shapes = []
        for link in root.findall("link"):
            for i, vis in enumerate(link.findall("visual")):
                geom = vis.find("geometry")
                if geom is None or len(geom) == 0:
                    continue
                g = geom[0]
                if g.tag == "box":
                    size = tuple(_floats(g.get("size"), 3))
                elif g.tag == "cylinder":
                    size = (float(g.get("radius")), float(g.get("length")))
                elif g.tag == "sphere":
                    size = (float(g.get("radius")),)
                else:
                    continue
                shapes.append(Shape(link.get("name"), i, g.tag, size, _origin(vis.find("origin")),
                                    _rgba(vis.find("material"), named)))
    except (ET.ParseError, TypeError, ValueError) as exc:
        raise ConfigError(source, None, f"cannot read the URDF's visuals: {exc}") from None
    return shapes
