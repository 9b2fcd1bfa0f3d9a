"""A sweep's trials summarised per row: mean, std and count over seeds, and the best row per metric."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from registry import ConfigError
from zoo.store.keys import metric_key


def summarise(runs: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """Mean, std and count over seeds per configuration; columns (metric as named, 'mean'|'std'|'n')."""
    present = [m for m in metrics if metric_key(m) in runs]
    if not present:
        have = sorted(c for c in runs.columns if "/" in c)
        raise ConfigError(f"none of the metrics {', '.join(metrics)} was logged by this sweep's trials "
                          f"(logged: {', '.join(have) or 'none'}); pick some with --metrics")
    values = runs[["config", *[metric_key(m) for m in present]]].set_axis(["config", *present], axis=1)
    grouped = values.groupby("config", sort=False)[present]
    out = pd.concat({"mean": grouped.mean(), "std": grouped.std(ddof=1), "n": grouped.count()}, axis=1)
    return out.swaplevel(axis=1).sort_index(axis=1, level=0, sort_remaining=False)[present]


def best_rows(summary: pd.DataFrame, higher_is_better: Callable[[str], bool],
              is_reference: Callable[[str], bool]) -> dict[str, set[str]]:
    """The configurations with the best mean per metric (in the metric registry's direction); ties all win;
    references are never best."""
    best = {}
    for m in dict.fromkeys(summary.columns.get_level_values(0)):
        if is_reference(m):
            continue
        means = summary[(m, "mean")]
        if means.notna().any():
            top = means.max() if higher_is_better(m) else means.min()
            best[m] = set(means.index[np.isclose(means, top, rtol=1e-9, atol=0)])
    return best


def pareto_front(summary: pd.DataFrame, objectives: list[tuple[str, str]]) -> list[str]:
    """The rows no other row beats on every objective (means over seeds; `objectives`: (metric, min|max)), in the
    summary's order. A row missing an objective is left out."""
    present = [(m, mode) for m, mode in objectives if (m, "mean") in summary.columns]
    if len(present) < len(objectives):
        return []
    # as losses: lower is better on every column
    points = pd.DataFrame({m: summary[(m, "mean")] * (-1 if mode == "max" else 1) for m, mode in present}).dropna()
    values = points.to_numpy()
    front = [row for row, v in zip(points.index, values)
             if not ((values <= v).all(axis=1) & (values < v).any(axis=1)).any()]
    return front
