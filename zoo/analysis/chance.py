"""The learned-row guard: a row at chance says nothing about the components it ablates.

A seed has learned on a metric when it clears its chance level by the larger of two bars: THRESHOLD of the way from
chance to the ceiling, and the family's absolute MARGIN. Its chance level is max(reference, 0) plus NOISE times the
reference's own seed std in the row: a negative reference does not lower the bar, and a reference that is noisy
across seeds raises it. A row has learned when every seed has (at small budgets a row can learn on some seeds and
stay at chance on others, and a mean over such seeds says nothing about the component).

Each family declares its references, its margin and its primary metric in the metric registry (`chance=` on
`METRICS.register`):

    probe      probe/r2 against probe/r2_random_idm (the same model with a re-initialised IDM), ceiling 1, margin 0.1;
               primary: the in-domain probe/r2
    util       U@h against 0 (the mean latent), ceiling 100 %, margin 5 points; primary: U@1
    planning   success against the random-action policy's, ceiling the Simulator's, margin 5 points; primary: the
               aggregate success

A claim asks two things (zoo.analysis.claims): has every row learned on its family's primary metric (else the claim
is not tested), and is the row claimed to be better off chance on the claim's own metric (else not tested either).
A row that learned on its family but sits at chance on the claimed metric is a measured outcome: the claim may be
exactly that this row fails there (AdaLN's U@8).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from zoo.store.keys import metric_name

THRESHOLD = 0.1
NOISE = 2.0  # the reference's seed std allowed for: a seed must clear the reference's noise, not only its mean
RULE = (f"A seed has learned on a metric when it clears chance by at least {THRESHOLD:.0%} of the way to the ceiling "
        "and by the family's absolute margin, chance being max(reference, 0) plus twice the reference's seed std "
        "(probe R² against a re-initialised IDM's, margin 0.1; utilization U against 0, margin 5 points; planning "
        "success against random actions', margin 5 points). A claim is not tested when one of its rows has not "
        "learned, on every seed, on its family's primary metric (the in-domain probe R², U@1, the aggregate "
        "success), or when a row it claims better is at chance on the claim's own metric; a row that learned but "
        "is at chance on the claimed metric is a measured outcome.")


@dataclasses.dataclass(frozen=True)
class Chance:
    """Where a metric's chance and ceiling are: MLflow keys logged beside it, or constants."""

    value: str            # the key compared (a probe/mse claim is guarded on probe/r2)
    chance: str | float
    ceiling: str | float
    margin: float = 0.0   # the family's absolute bar above chance, in the value's units
    primary: Chance | None = None  # the family's primary metric, where "has this row learned" is asked; None: this one

    @property
    def learned_on(self) -> Chance:
        return self.primary or self


def _column(runs: pd.DataFrame, ref: str | float) -> pd.Series | None:
    if isinstance(ref, str):
        return runs.get(ref)
    return pd.Series(float(ref), index=runs.index)


def chance_level(reference: pd.Series) -> float:
    """max(reference, 0) plus NOISE of its seed std: the level one row's seeds must clear."""
    ref = reference.dropna().to_numpy(float)
    if not len(ref):
        return float("nan")
    noise = float(np.std(ref, ddof=1)) if len(ref) > 1 else 0.0
    return max(float(ref.mean()), 0.0) + NOISE * noise


def bar(chance: float, ceiling: float, margin: float) -> float:
    """The value a seed must reach: chance plus the larger of THRESHOLD of the span and the margin."""
    return chance + max(THRESHOLD * (ceiling - chance), margin)


def progress(runs: pd.DataFrame, ref: Chance) -> pd.Series | None:
    """Per trial, how far past its bar the trial is as a fraction of the span (>= 0: learned), with the chance level
    of the trials given as one row; None when a reference was not logged."""
    cols = [_column(runs, r) for r in (ref.value, ref.chance, ref.ceiling)]
    if any(c is None for c in cols):
        return None
    value, chance, ceiling = cols
    level = chance_level(chance)
    top = float(np.nanmean(ceiling)) if ceiling.notna().any() else float("nan")
    span = top - level
    if not np.isfinite(span) or abs(span) <= 1e-12:
        return pd.Series(np.nan, index=runs.index)
    return (value - bar(level, top, ref.margin)) / span


def at_chance(runs: pd.DataFrame, ref: Chance) -> tuple[bool | None, str]:
    """(whether the trials of one row are at chance: some seed under its bar, the reason in one line); None when
    it cannot be told."""
    share = progress(runs, ref)
    missing = [r for r in (ref.value, ref.chance, ref.ceiling) if isinstance(r, str) and r not in runs]
    if share is None or share.dropna().empty:
        return None, f"no {', '.join(missing) or 'reference'} logged to tell it from chance"
    share = share.dropna()
    value = float(np.nanmean(runs[ref.value]))
    level = chance_level(_column(runs, ref.chance))
    top = float(np.nanmean(_column(runs, ref.ceiling)))
    against = f"chance {level:.3g}" + (f" ({ref.chance} with its seed noise)" if isinstance(ref.chance, str) else "")
    low = int((share < 0).sum())
    text = (f"{metric_name(ref.value)} {value:.3g} against {against}; {low} of {len(share)} seeds under "
            f"{bar(level, top, ref.margin):.3g}")
    return low > 0, text
