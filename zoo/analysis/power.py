"""What a claim's seeds can show: effect sizes, the smallest effect the test as run detects, the seeds a row would
need, the probability of improvement, and Holm's correction across a file's decisions."""
from __future__ import annotations

import math

import numpy as np

# scipy.stats and scipy.optimize are imported in the functions that use them: ~1 s that a sweep's validation and a
# table without claims never need

POWER = 0.8
MAX_SEEDS = 1000  # beyond this a claim is, for us, not measurable


def hedges_g(x: np.ndarray, y: np.ndarray, sign: float = 1.0) -> float:
    """Hedges' g of sign * (mean(x) - mean(y)): Cohen's d on the pooled std, times the small-sample correction J."""
    nx, ny = len(x), len(y)
    pooled = math.sqrt(((nx - 1) * np.var(x, ddof=1) + (ny - 1) * np.var(y, ddof=1)) / (nx + ny - 2))
    if pooled == 0:
        return math.nan
    j = 1 - 3 / (4 * (nx + ny) - 9)
    return sign * float(np.mean(x) - np.mean(y)) / pooled * j


def pair_power(d: float, n_a: int, n_b: int, alpha: float) -> float:
    """Power of a one-sided two-sample t-test at `alpha` for a true standardised effect d (equal spread)."""
    from scipy import stats
    df = n_a + n_b - 2
    return float(stats.nct.sf(stats.t.ppf(1 - alpha, df), df, d * math.sqrt(n_a * n_b / (n_a + n_b))))


def per_pair_power(pairs: int, power: float = POWER) -> float:
    """The power each of `pairs` pairs needs for all of them to reach `power` together (as if independent)."""
    return power ** (1 / max(pairs, 1))


def detectable_d(n_a: int, n_b: int, alpha: float = 0.05, power: float = POWER) -> float:
    """The smallest standardised effect a one-sided two-sample t-test at `alpha` detects with probability `power`, for
    n_a and n_b seeds (equal spread; Welch's test needs at least this)."""
    from scipy import optimize
    if min(n_a, n_b) < 2:
        return math.inf
    return optimize.brentq(lambda d: pair_power(d, n_a, n_b, alpha) - power, 1e-6, 1000.0)


def seeds_needed(g: float, alpha: float, power: float = POWER) -> int | None:
    """Seeds per row (both rows alike) for a one-sided t-test at `alpha` to reach `power` at effect g; None when g is
    not in the claimed direction or needs more than MAX_SEEDS."""
    if not math.isfinite(g) or g <= 0:
        return None
    if pair_power(g, MAX_SEEDS, MAX_SEEDS, alpha) < power:
        return None
    low, high = 2, MAX_SEEDS  # power rises with n: bisect for the first n that reaches it
    while low < high:
        mid = (low + high) // 2
        low, high = (mid + 1, high) if pair_power(g, mid, mid, alpha) < power else (low, mid)
    return low


def probability_of_improvement(x: np.ndarray, y: np.ndarray, sign: float = 1.0) -> float:
    """P(a seed of x beats a seed of y) in the claimed direction (sign +1: larger is better), ties counted half: the
    Mann-Whitney statistic over n_x * n_y, as rliable reports it."""
    diff = sign * (np.asarray(x, float)[:, None] - np.asarray(y, float)[None, :])
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given (family-wise error across the decisions)."""
    order = sorted(range(len(pvalues)), key=lambda i: pvalues[i])
    adjusted, running = [1.0] * len(pvalues), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(pvalues) - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted
