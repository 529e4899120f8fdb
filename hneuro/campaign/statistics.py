"""The statistics the campaign's report rests on, apart from what they are about.

Rates with exact (Clopper–Pearson) 95 % intervals — with 0 events in n trials the upper end is
≈ 3.7/n, which is what "never happened" can honestly claim — percentiles, the exact two-sided
McNemar test on paired outcomes and Spearman's rank correlation. A statistic with nothing
behind it is None (printed as :data:`DASH`), never a number.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import binomtest, spearmanr

DASH = "—"


@dataclass(frozen=True)
class Rate:
    """k events in n trials."""

    k: int
    n: int

    @property
    def value(self) -> float | None:
        return self.k / self.n if self.n else None

    def interval(self) -> tuple[float, float] | None:
        """The exact 95 % interval of the rate (None without trials)."""
        if not self.n:
            return None
        ci = binomtest(self.k, self.n).proportion_ci(0.95, method="exact")
        return float(ci.low), float(ci.high)

    def text(self) -> str:
        if not self.n:
            return DASH
        lo, hi = self.interval()
        return f"{self.k}/{self.n} = {100 * self.value:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"

    def to_json(self) -> dict:
        return {"k": self.k, "n": self.n, "rate": self.value, "ci95": self.interval()}


def percentile(x, q: float) -> float:
    return float(np.percentile(x, q))


def mcnemar_p(only_a: int, only_b: int) -> float | None:
    """Exact two-sided McNemar p-value from the discordant pairs (None: no discordant pair)."""
    return float(binomtest(only_a, only_a + only_b).pvalue) if only_a + only_b else None


def spearman(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Spearman's ρ of x and y; None with fewer than 3 pairs or a constant side."""
    if len(x) <= 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    return float(spearmanr(x, y).statistic)


def quartile_edges(values: Sequence[float]) -> list[float]:
    """The distinct quartile edges (min, q1, median, q3, max) of ``values``."""
    return [float(e) for e in np.unique(np.quantile(values, [0.0, 0.25, 0.5, 0.75, 1.0]))]
