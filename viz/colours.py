"""Colours shared by the plots and the 3-D scene (RGB in 0-1)."""

from __future__ import annotations

import numpy as np

FRESH_RGB = np.array([0.20, 0.70, 0.30])  # green: μ at or above its value at toe-off
FATIGUED_RGB = np.array([0.85, 0.10, 0.10])  # red: μ at or below the floor μ₀
DESIRED_RGB = 0x555555
ACTUAL_RGB = 0x1F77B4
PREDICTION_RGB = 0xFF7F0E
OBSTACLE_RGB = 0x8C564B  # brown, so it is not mistaken for a fatigued (red) segment


def freshness(mu: dict[str, float], mu_fresh: dict[str, float], mu0: dict[str, float]) -> float:
    """How far the ankle muscles are from their floors: 1 fresh (μ ≥ μ(t0)), 0 at μ ≤ μ₀.

    The least fresh of pf and df counts (either one at its floor limits the ankle). Each muscle
    is scaled between its own μ₀ and μ(t0) because the two floors may differ."""
    values = []
    for m in ("pf", "df"):
        if m not in mu or m not in mu0:
            continue
        lo, hi = mu0[m], mu_fresh.get(m, 1.0)
        if hi - lo <= 1e-12:  # μ(t0) at the floor already: fresh only while above it
            values.append(1.0 if mu[m] > lo else 0.0)
        else:
            values.append(float(np.clip((mu[m] - lo) / (hi - lo), 0.0, 1.0)))
    return min(values) if values else 1.0


def fatigue_rgb(s: float) -> list[float]:
    """Colour for freshness ``s`` in [0, 1]: red (fatigued) to green (fresh), linearly."""
    s = float(np.clip(s, 0.0, 1.0))
    return [float(c) for c in FATIGUED_RGB + s * (FRESH_RGB - FATIGUED_RGB)]


def rgb_hex(rgb) -> int:
    """0-1 RGB triple as the 0xRRGGBB integer meshcat materials take."""
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b
