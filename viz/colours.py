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


# One look per actuator, the same in every figure. Any two that can share an axis differ in
# colour and in dash, and carry different markers placed at interleaved samples: pf and df
# often hold the same μ (both start at μ(t₀)) and would otherwise hide one another.
ACTUATOR_STYLE: dict[str, dict] = {
    "hm": {"color": "tab:purple", "ls": "-", "marker": "D"},
    "km": {"color": "tab:brown", "ls": "--", "marker": "v"},
    "kf": {"color": "tab:green", "ls": "-", "marker": "^"},
    "ke": {"color": "tab:olive", "ls": "--", "marker": "x"},
    "pf": {"color": "tab:blue", "ls": "-", "marker": "o"},
    "df": {"color": "tab:orange", "ls": "--", "marker": "s"},
}
# the second of each pair that shares an axis puts its markers half-way between the first's
_MARKER_PHASE = {"hm": 0.0, "km": 0.5, "kf": 0.0, "ke": 0.5, "pf": 0.0, "df": 0.5}
COMMAND_RGB = "0.2"  # what the controller sent (dark grey steps), beside the actuator's response
FLOOR_RGB = "tab:red"  # the fatigue floor μ₀: the line not to cross


def line_style(name: str, n_points: int, *, markers: int = 8) -> dict:
    """Matplotlib keyword arguments of actuator ``name``'s line over ``n_points`` samples:
    colour, dash and about ``markers`` markers (hollow on dashed lines), the two of a pair
    interleaved so coinciding lines show both kinds of marker side by side."""
    style = dict(ACTUATOR_STYLE[name])
    every = max(2, n_points // markers)
    style["markevery"] = (int(round(_MARKER_PHASE[name] * every)), every)
    style["ms"] = 5
    style["markerfacecolor"] = "none" if style["ls"] != "-" else style["color"]
    return style
