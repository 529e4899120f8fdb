"""The obstacle in the sagittal plane: a disc or an ellipse, its barrier and the toe's clearance.

An ellipse with semi-axes (a, b) [m] along x and z before a rotation by θ [rad] (counter-
clockwise, x forward, z up) is the set (z − z_c)ᵀ Q (z − z_c) ≤ 1 with
Q = R(θ) diag(1/a², 1/b²) R(θ)ᵀ. Its barrier is that quadratic form scaled by ρ² = a b,

    h₁ = (z − z_c)ᵀ P (z − z_c) − ρ²,    P = ρ² Q  (det P = 1),

so a circle (a = b = R) has P = I and ρ = R: the paper's (20) exactly. ρ is the radius of the
disc with the ellipse's area; the OCP scales the row by 1/ρ² as it scales a disc's by 1/R².
The robust term of this h₁ is derived in :func:`hneuro.control.barriers.obstacle_robust_term`.

Clearance is the signed Euclidean distance from the toe to the boundary (< 0 inside), exact for
a disc and for an ellipse to ~1e-12 m (nearest of 1024 boundary samples, then Newton on the
boundary parameter). numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_SAMPLES = 1024  # boundary samples seeding the ellipse distance
_NEWTON = 8


@dataclass(frozen=True)
class ObstacleShape:
    """A disc (``semi_axes`` equal, angle 0) or an ellipse; SI units."""

    center: tuple[float, float]  # (x, z) [m] in the hip frame
    semi_axes: tuple[float, float]  # (a, b) [m] along x and z before rotation
    angle_rad: float = 0.0  # counter-clockwise rotation of the axes [rad]

    def __post_init__(self) -> None:
        values = (*self.center, *self.semi_axes, self.angle_rad)
        if not all(map(math.isfinite, values)) or min(self.semi_axes) <= 0.0:
            raise ValueError(f"an obstacle needs a finite centre and positive semi-axes, got "
                             f"{self}")

    @classmethod
    def disc(cls, center, radius: float) -> ObstacleShape:
        """The disc of ``radius`` [m] at ``center`` (2,) [m]."""
        c = np.asarray(center, float)
        return cls((float(c[0]), float(c[1])), (float(radius), float(radius)))

    @property
    def is_disc(self) -> bool:
        return self.semi_axes[0] == self.semi_axes[1]

    @property
    def center_array(self) -> np.ndarray:
        return np.array(self.center, float)

    @property
    def radius(self) -> float:
        """ρ = √(a b) [m]: the disc's radius; for an ellipse, that of the disc of equal area."""
        a, b = self.semi_axes
        return a if a == b else math.sqrt(a * b)

    @property
    def stretch(self) -> float:
        """λ_max(P) = max(a, b) / min(a, b) (1 for a disc): the factor on Theorem 1's ζ₁."""
        return max(self.semi_axes) / min(self.semi_axes)

    def shape_matrix(self) -> np.ndarray:
        """P = ρ² R(θ) diag(1/a², 1/b²) R(θ)ᵀ (2, 2), symmetric with det P = 1 (I for a disc)."""
        if self.is_disc:
            return np.eye(2)
        a, b = self.semi_axes
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        rot = np.array([[c, -s], [s, c]])
        return (a * b) * (rot @ np.diag([1.0 / a**2, 1.0 / b**2]) @ rot.T)

    def inflated(self, margin: float) -> ObstacleShape:
        """Every semi-axis longer by ``margin`` [m] (a disc's radius + margin, exactly)."""
        a, b = self.semi_axes
        return ObstacleShape(self.center, (a + margin, b + margin), self.angle_rad)

    def barrier(self, points) -> np.ndarray:
        """h₁ [m²] at toe positions ``points`` (n, 2) or (2,)."""
        d = np.atleast_2d(np.asarray(points, float)) - self.center_array
        if self.is_disc:
            return np.sum(d**2, axis=1) - self.radius**2
        return np.einsum("ni,ij,nj->n", d, self.shape_matrix(), d) - self.radius**2

    def clearance(self, points) -> np.ndarray:
        """Signed distance [m] from ``points`` (n, 2) or (2,) to the boundary; < 0 inside."""
        d = np.atleast_2d(np.asarray(points, float)) - self.center_array
        if self.is_disc:
            return np.linalg.norm(d, axis=1) - self.radius
        a, b = self.semi_axes
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        x, y = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c  # the ellipse's frame
        th = np.linspace(0.0, 2.0 * np.pi, _SAMPLES, endpoint=False)
        gap = (a * np.cos(th)[None] - x[:, None]) ** 2 + (b * np.sin(th)[None] - y[:, None]) ** 2
        t = th[np.argmin(gap, axis=1)]
        for _ in range(_NEWTON):  # stationary points of ‖e(t) − p‖² on the boundary e(t)
            ex, ey = a * np.cos(t) - x, b * np.sin(t) - y
            f = -a * np.sin(t) * ex + b * np.cos(t) * ey
            df = (a**2 * np.sin(t) ** 2 + b**2 * np.cos(t) ** 2 - a * np.cos(t) * ex
                  - b * np.sin(t) * ey)
            step = np.where(df > 0.0, f / np.where(df > 0.0, df, 1.0), 0.0)
            t = t - np.clip(step, -0.05, 0.05)  # the seed is within 2π/1024 of the minimum
        dist = np.hypot(a * np.cos(t) - x, b * np.sin(t) - y)
        inside = (x / a) ** 2 + (y / b) ** 2 < 1.0
        return np.where(inside, -dist, dist)
