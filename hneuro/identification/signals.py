"""What the identification derives from a recording's samples before any fit.

- :func:`smooth`: a Savitzky–Golay filter (cubic, a 0.2 s window), the same for every
  signal that enters one equation, so the equation holds between filtered signals (a filter is
  linear; the model is smooth over the window) and q̈, the derivative of the measured q̇, is
  not noise.
- :func:`activation`: the exact first-order hold of ȧ = (u − a)/T (the plant holds each command
  over a sample), optionally ``delay`` [s] late — a whole number of samples plus a fraction,
  which is exact too: the held command switches inside the step.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter, savgol_filter

WINDOW_S = 0.2
POLYORDER = 3


def window(rate_hz: float, window_s: float = WINDOW_S) -> int:
    """The filter's window of ``window_s`` [s] in samples: odd, at least POLYORDER + 2."""
    n = int(round(window_s * rate_hz))
    n += 1 - n % 2
    return max(n, POLYORDER + 2 + (POLYORDER + 1) % 2)


def smooth(x: np.ndarray, rate_hz: float, deriv: int = 0, window_s: float = WINDOW_S
           ) -> np.ndarray:
    """x (n, …) filtered along its first axis; ``deriv`` = 1 gives its time derivative."""
    return savgol_filter(x, window(rate_hz, window_s), POLYORDER, deriv=deriv, delta=1.0 / rate_hz,
                         axis=0, mode="interp")


def delayed(u: np.ndarray, lag: int) -> np.ndarray:
    """u (n, …) ``lag`` samples late; before the recording, its first row (a steady start)."""
    if lag <= 0:
        return u.copy()
    return np.concatenate([np.repeat(u[:1], lag, axis=0), u[:-lag]], axis=0)


def activation(u: np.ndarray, T: float | np.ndarray, dt: float, delay: float = 0.0,
               a0: np.ndarray | float | None = None) -> np.ndarray:
    """a (n, …) at the sample times from the commands u (n, …) held over each sample, reaching
    the actuator ``delay`` [s] late; a0: the activation at the first sample (default: u's first
    row, a steady start)."""
    u = np.asarray(u, float)
    lag = int(np.floor(delay / dt + 1e-9))
    frac = delay / dt - lag
    late, later = delayed(u, lag), delayed(u, lag + 1)
    T = np.asarray(T, float)
    e = np.exp(-dt / T)
    e2 = np.exp(-(1.0 - frac) * dt / T)
    # over [t_k, t_k+1]: later[k] for frac·dt, then late[k]; a_k+1 = e a_k + x_k
    x = (e2 - e) * later + (1.0 - e2) * late
    first = np.broadcast_to(np.asarray(u[0] if a0 is None else a0, float), u.shape[1:])
    flat_x = x.reshape(len(u), -1)
    e_flat = np.broadcast_to(e, u.shape[1:]).ravel()
    out = np.empty_like(flat_x)
    out[0] = first.ravel()
    for j in range(flat_x.shape[1]):
        out[1:, j] = lfilter([1.0], [1.0, -e_flat[j]], flat_x[:-1, j],
                             zi=[e_flat[j] * out[0, j]])[0]
    return out.reshape(u.shape)
