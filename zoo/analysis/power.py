"""What a claim's seeds can show: the smallest effect it could detect, and Holm's correction across claims."""
from __future__ import annotations

import math

from scipy import optimize, stats

POWER = 0.8


def detectable_d(n_a: int, n_b: int, alpha: float = 0.05, power: float = POWER) -> float:
    """The smallest Cohen's d a one-sided two-sample t-test at `alpha` detects with probability `power`, for n_a and
    n_b seeds (equal spread; Welch's test needs at least this)."""
    if min(n_a, n_b) < 2:
        return math.inf
    df = n_a + n_b - 2
    critical = stats.t.ppf(1 - alpha, df)
    scale = math.sqrt(n_a * n_b / (n_a + n_b))  # the noncentrality per unit of d
    return optimize.brentq(lambda d: stats.nct.sf(critical, df, d * scale) - power, 1e-6, 100.0)


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given (family-wise error across the claims)."""
    order = sorted(range(len(pvalues)), key=lambda i: pvalues[i])
    adjusted, running = [1.0] * len(pvalues), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(pvalues) - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted
