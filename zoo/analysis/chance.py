"""The learned-row guard: a row at chance on a metric family says nothing about the components it ablates.

One rule for every family: a row has learned when each of its seeds closes at least THRESHOLD of the way from its
chance reference to the metric's ceiling, progress = (value - chance) / (ceiling - chance). Every seed, not the
mean: at small budgets a row can learn on some seeds and stay at chance on others, and a mean over such seeds says
nothing about the component. Each family declares its references in the metric registry (`chance=` on
`METRICS.register`):

    probe      probe/r2 against probe/r2_random_idm (the same model with a re-initialised IDM), ceiling 1
    util       U@h against 0 (the mean latent), ceiling 100 %
    planning   success against the random-action policy's, ceiling the Simulator's success
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

THRESHOLD = 0.1
RULE = (f"A row has learned when each of its seeds closes at least {THRESHOLD:.0%} of the way from its "
        "chance reference to the ceiling (probe R² against a re-initialised IDM's, ceiling 1; utilization U against "
        "0, ceiling 100 %; planning success against random actions', ceiling the Simulator's); a claim with a row "
        "below that on its metric family is not tested.")


@dataclasses.dataclass(frozen=True)
class Chance:
    """Where a metric's chance and ceiling are: MLflow keys logged beside it, or constants."""

    value: str            # the key compared (a probe/mse claim is guarded on probe/r2)
    chance: str | float
    ceiling: str | float


def _column(runs: pd.DataFrame, ref: str | float) -> pd.Series | None:
    if isinstance(ref, str):
        return runs.get(ref)
    return pd.Series(float(ref), index=runs.index)


def progress(runs: pd.DataFrame, ref: Chance) -> pd.Series | None:
    """Per trial, the fraction of the way from chance to the ceiling; None when a reference was not logged."""
    cols = [_column(runs, r) for r in (ref.value, ref.chance, ref.ceiling)]
    if any(c is None for c in cols):
        return None
    value, chance, ceiling = cols
    span = (ceiling - chance).where(lambda s: s.abs() > 1e-12)
    return (value - chance) / span


def at_chance(runs: pd.DataFrame, ref: Chance) -> tuple[bool | None, str]:
    """(whether the trials of one row are at chance: some seed below THRESHOLD, the reason in one line); None when
    it cannot be told."""
    share = progress(runs, ref)
    missing = [r for r in (ref.value, ref.chance, ref.ceiling) if isinstance(r, str) and r not in runs]
    if share is None or share.dropna().empty:
        return None, f"no {', '.join(missing) or 'reference'} logged to tell it from chance"
    share = share.dropna()
    value = float(np.nanmean(runs[ref.value]))
    chance = float(np.nanmean(_column(runs, ref.chance)))
    low = int((share < THRESHOLD).sum())
    against = f"{ref.chance} {chance:.3g}" if isinstance(ref.chance, str) else f"chance {chance:.3g}"
    text = (f"{ref.value} {value:.3g} against {against}; {low} of {len(share)} seeds under "
            f"{THRESHOLD:.0%} of the way to the ceiling")
    return low > 0, text

