"""Standard errors of a least-squares fit whose residuals are correlated in time.

The residuals of an equation between filtered signals are not white: neighbouring samples share
the filter's window (and the model's slow errors). The plain σ² (JᵀJ)⁻¹ then claims too much;
the Newey–West estimator (JᵀJ)⁻¹ S (JᵀJ)⁻¹, S the Bartlett-weighted sum of the scores' lagged
products, does not (Newey & West 1987).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LAG_S = 0.3  # the correlation the filter and the slow model errors leave: a few windows
# The muscles' residuals stay correlated far longer: an error in the fatigue state μ lasts as long
# as μ does (tens of seconds); at the 0.3 s lag the fatigue and recovery times' errors were
# 2.5-3.3 standard errors on the mismatch people (experiments/identification/notes.md).
MUSCLE_LAG_S = 2.0


@dataclass(frozen=True)
class Fit:
    """Per parameter (``names``): prior, estimate, standard error, whether it was free (its
    information sufficed) and the number of samples the fit used."""

    names: tuple[str, ...]
    prior: np.ndarray
    estimate: np.ndarray
    std_error: np.ndarray
    free: np.ndarray
    rows: int


def newey_west(J: np.ndarray, r: np.ndarray, lag: int = 30) -> np.ndarray:
    """Covariance (p, p) of the least-squares estimate from J (n, m, p) — the residual's
    Jacobian, m residuals per sample — and the residuals r (n, m), both weighted."""
    n, _, p = J.shape
    H = np.einsum("nmi,nmj->ij", J, J)
    g = np.einsum("nmi,nm->ni", J, r)
    S = g.T @ g
    for ell in range(1, min(lag, n - 1) + 1):
        w = 1.0 - ell / (lag + 1.0)
        G = g[ell:].T @ g[:-ell]
        S += w * (G + G.T)
    try:
        Hi = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.inf)
    dof = max(n * J.shape[1] - p, 1) / (n * J.shape[1])
    return Hi @ S @ Hi / dof
