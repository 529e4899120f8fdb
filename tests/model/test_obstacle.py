"""The obstacle shapes: the ellipse barrier's sign, its reduction to the disc, the clearance."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.model.obstacle import ObstacleShape

ELLIPSE = ObstacleShape((0.1, -0.9), (0.06, 0.025), 0.4)


def _boundary(shape: ObstacleShape, n: int) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    a, b = shape.semi_axes
    c, s = np.cos(shape.angle_rad), np.sin(shape.angle_rad)
    x, y = a * np.cos(t), b * np.sin(t)
    return np.column_stack([x * c - y * s, x * s + y * c]) + shape.center_array


def test_ellipse_barrier_sign_on_inside_and_outside_the_boundary():
    on = _boundary(ELLIPSE, 64)
    c = ELLIPSE.center_array
    np.testing.assert_allclose(ELLIPSE.barrier(on), 0.0, atol=1e-15)
    assert np.all(ELLIPSE.barrier(c + 0.9 * (on - c)) < 0.0)
    assert np.all(ELLIPSE.barrier(c + 1.1 * (on - c)) > 0.0)
    assert ELLIPSE.barrier(c)[0] == pytest.approx(-ELLIPSE.radius**2)


def test_a_circle_is_todays_disc():
    disc = ObstacleShape.disc((0.1, -0.9), 0.04)
    same = ObstacleShape((0.1, -0.9), (0.04, 0.04), 0.0)
    assert disc == same and disc.is_disc and disc.radius == 0.04
    np.testing.assert_array_equal(disc.shape_matrix(), np.eye(2))
    pts = np.random.default_rng(1).uniform(-0.2, 0.2, (50, 2)) + disc.center_array
    d = pts - disc.center_array
    np.testing.assert_array_equal(disc.barrier(pts), np.sum(d**2, axis=1) - 0.04**2)
    np.testing.assert_array_equal(disc.clearance(pts), np.linalg.norm(d, axis=1) - 0.04)
    assert disc.inflated(0.001).radius == 0.04 + 0.001


def test_shape_matrix_has_unit_determinant_and_the_area_radius():
    P = ELLIPSE.shape_matrix()
    assert np.linalg.det(P) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(P, P.T)
    assert ELLIPSE.radius == pytest.approx(np.sqrt(0.06 * 0.025))
    # λ_max(P) = a/b, the factor on ζ₁ (barriers.obstacle_robust_term)
    assert np.linalg.eigvalsh(P).max() == pytest.approx(0.06 / 0.025) == ELLIPSE.stretch


def test_ellipse_clearance_is_the_signed_euclidean_distance():
    rng = np.random.default_rng(0)
    pts = ELLIPSE.center_array + rng.uniform(-0.1, 0.1, (400, 2))
    dense = _boundary(ELLIPSE, 200_000)  # brute force: spacing ~2e-6 m
    brute = np.min(np.linalg.norm(pts[:, None] - dense[None], axis=2), axis=1)
    clearance = ELLIPSE.clearance(pts)
    np.testing.assert_allclose(np.abs(clearance), brute, atol=1e-8)
    np.testing.assert_array_equal(clearance < 0.0, ELLIPSE.barrier(pts) < 0.0)
    assert np.any(clearance < 0.0) and np.any(clearance > 0.0)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="positive semi-axes"):
        ObstacleShape((0.0, 0.0), (0.05, 0.0))
    with pytest.raises(ValueError, match="finite"):
        ObstacleShape((np.nan, 0.0), (0.05, 0.05))
