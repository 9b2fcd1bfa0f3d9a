"""Does reconstruction rank action quality? The reconstruction-action mismatch of paper Fig. 1, across trials.

One metric per action family is rank-correlated with val/rec_loss over the trials: the probe (probe/mse; each other
probed dataset, probe/<data>/mse, is a family of its own), utilization (the U@h the sweep's table names, else its
longest horizon) and planning (planning/aggregate_norm). probe/r2 is not counted beside probe/mse: on one test set
it is the same ranking. Rollout feature MSE (rollout/mse@k) is a multi-step reconstruction error, so it is shown
apart and not counted as an action metric.

alignment is Spearman's rho signed so that +1 means a lower reconstruction loss goes with better actions. The trials
are presets x seeds, not independent draws, so its interval is a percentile bootstrap over presets: each resample
draws presets with replacement and keeps all seeds of a drawn preset together. On each metric the paper's claim
(reconstruction does not predict action quality) holds when the interval's upper bound is below ALIGNED, does not
hold when its lower bound is above ALIGNED, and is inconclusive otherwise. A metric on which no trial is off chance
(zoo.analysis.chance) is not counted: noise ranked against noise shows nothing.
"""
from __future__ import annotations

import re

import numpy as np
import pandas as pd
from scipy import stats

from zoo.analysis.chance import THRESHOLD, Chance, progress
from zoo.analysis.facts import NO_FACTS, MetricFacts

REC = "val/rec_loss"
ALIGNED = 0.5
LEVEL = 0.95
MIN_PRESETS = 4
BOOTSTRAP = 2000
HOLDS, FAILS, INCONCLUSIVE = "holds", "does not hold", "inconclusive"
PROBE = re.compile(r"^probe/(\w+/)?mse$")
UTIL = re.compile(r"^util/U_(\d+)$")
ROLLOUT = re.compile(r"^rollout/mse_([2-9]|\d\d+)$")  # one step is the reconstruction itself
PLANNING = "planning/aggregate_norm"
RULE = (f"alignment: Spearman ρ between {REC} and the metric across trials, signed so that +1 means a lower "
        f"reconstruction loss goes with better actions; interval: {LEVEL:.0%} bootstrap over presets (the seeds of a "
        f"preset resampled together). The claim holds on a metric when the interval lies below {ALIGNED}, does not "
        f"hold when it lies above, and is inconclusive when it spans {ALIGNED}.")


def action_metrics(columns, named: list[str] = ()) -> list[str]:
    """One metric per action family among the logged `columns` (MLflow keys); `named`: the sweep table's metrics,
    which pick the utilization horizon."""
    columns = list(columns)
    out = sorted(c for c in columns if PROBE.match(c))
    horizons = sorted((int(m.group(1)), c) for c in columns if (m := UTIL.match(c)))
    if horizons:
        chosen = [c for _, c in horizons if c in {n.replace("@", "_") for n in named}]
        out.append(chosen[0] if chosen else horizons[-1][1])
    if PLANNING in columns:
        out.append(PLANNING)
    return out


def rank_alignment(rec: np.ndarray, metric: np.ndarray, higher_is_better: bool) -> float:
    rho = stats.spearmanr(rec, metric).statistic
    return float(-rho if higher_is_better else rho)


def _rowwise_spearman(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair of (B, n) arrays; NaN where a row is constant."""
    rx, ry = stats.rankdata(x, axis=1), stats.rankdata(y, axis=1)
    rx, ry = rx - rx.mean(1, keepdims=True), ry - ry.mean(1, keepdims=True)
    denom = np.sqrt((rx**2).sum(1) * (ry**2).sum(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, (rx * ry).sum(1) / denom, np.nan)


def interval(rec, metric, presets, higher_is_better: bool, draws: int = BOOTSTRAP,
             seed: int = 0) -> tuple[float, float]:
    """The LEVEL percentile interval of the alignment, resampling presets with all their seeds."""
    rec, metric, presets = np.asarray(rec, float), np.asarray(metric, float), np.asarray(presets)
    groups = [np.flatnonzero(presets == p) for p in dict.fromkeys(presets)]
    rng = np.random.default_rng(seed)
    picks = rng.integers(len(groups), size=(draws, len(groups)))
    sizes = {len(g) for g in groups}
    if len(sizes) == 1:  # every preset has as many seeds: one array op
        idx = np.stack(groups)[picks].reshape(draws, -1)
        rhos = _rowwise_spearman(rec[idx], metric[idx])
    else:
        rhos = np.array([stats.spearmanr(rec[i], metric[i]).statistic
                         for i in (np.concatenate([groups[g] for g in row]) for row in picks)])
    aligned = -rhos if higher_is_better else rhos
    tail = (1 - LEVEL) / 2 * 100
    low, high = np.nanpercentile(aligned, [tail, 100 - tail])
    return float(low), float(high)


def verdict(low: float, high: float, presets: int) -> str:
    if presets < MIN_PRESETS:
        return INCONCLUSIVE
    if high < ALIGNED:
        return HOLDS
    if low > ALIGNED:
        return FAILS
    return INCONCLUSIVE


def _reason(state: str, low: float, high: float, presets: int) -> str:
    if presets < MIN_PRESETS:
        return f"too few presets to tell ({presets}, at least {MIN_PRESETS})"
    return {HOLDS: f"small: the interval lies below {ALIGNED}, so reconstruction does not rank it (the claim holds)",
            FAILS: f"aligned: the interval lies above {ALIGNED}, so better reconstruction goes with better actions "
                   "(the claim does not hold)",
            INCONCLUSIVE: f"inconclusive: the interval [{low:+.2f}, {high:+.2f}] spans {ALIGNED}"}[state]


def mismatch(runs: pd.DataFrame, facts: MetricFacts = NO_FACTS, named: list[str] = ()) -> pd.DataFrame:
    """One row per action metric (counted) and per rollout horizon (shown apart): n trials, presets, Spearman's rho,
    the alignment and its interval, the verdict. `runs`: one row per trial, a `config` column naming its preset;
    `facts`: the metric registry's chance references and directions (zoo.metrics.FACTS)."""
    rows = []
    if REC not in runs:
        return pd.DataFrame(rows)
    counted = action_metrics(runs.columns, named)
    for metric in counted + sorted(c for c in runs.columns if ROLLOUT.match(c)):
        columns = dict.fromkeys(["config", REC, metric, *_references(runs, facts.chance_of(metric))])
        trials = runs[list(columns)].dropna(subset=[REC, metric])
        presets = trials["config"].nunique()
        if len(trials) < 3 or trials[REC].nunique() < 2 or trials[metric].nunique() < 2:
            continue
        higher = facts.higher_is_better(metric)
        point = rank_alignment(trials[REC], trials[metric], higher)
        low, high = interval(trials[REC], trials[metric], trials["config"], higher)
        ref = facts.chance_of(metric)
        share = progress(trials, ref) if ref is not None else None
        at_chance = share is not None and bool((share.dropna() < THRESHOLD).all()) and share.notna().any()
        if metric not in counted:
            state, reason = "not counted", "a multi-step feature reconstruction error, not an action metric"
        elif at_chance:
            state, reason = "not counted", (f"at chance: no trial closes {THRESHOLD:.0%} of the way from chance to "
                                            "the ceiling, so there is no action quality to rank")
        else:
            state = verdict(low, high, presets)
            reason = _reason(state, low, high, presets)
        rows.append({"metric": metric, "n": len(trials), "presets": presets,
                     "spearman": stats.spearmanr(trials[REC], trials[metric]).statistic, "alignment": point,
                     "low": low, "high": high, "counted": state != "not counted", "at_chance": at_chance,
                     "verdict": state, "reason": reason})
    return pd.DataFrame(rows)


def _references(runs: pd.DataFrame, ref: Chance | None) -> list[str]:
    if ref is None:
        return []
    return [r for r in dict.fromkeys((ref.value, ref.chance, ref.ceiling)) if isinstance(r, str) and r in runs]


def conclusion(table: pd.DataFrame) -> str:
    """The sweep's answer in one sentence, from the counted action metrics."""
    if not len(table):
        return (f"Not enough data to test the paper's claim: it needs {REC} and an action metric on 3 or more "
                "trials.")
    counted = table[table["counted"]]
    chance = list(table.loc[table["at_chance"], "metric"])
    at = f" Not counted, at chance on every trial: {', '.join(chance)}." if chance else ""
    if not len(counted):
        return ("Not tested: no action metric is off chance on any trial, so there is no action quality for "
                f"reconstruction to rank.{at}")
    states = counted["verdict"]
    holds, fails = list(counted.loc[states == HOLDS, "metric"]), list(counted.loc[states == FAILS, "metric"])
    open_ = list(counted.loc[states == INCONCLUSIVE, "metric"])
    if len(holds) == len(counted):
        return (f"The paper's claim holds on this sweep: on every counted action metric ({', '.join(holds)}) the "
                f"alignment's interval lies below {ALIGNED}.{at}")
    if len(fails) == len(counted):
        return (f"The paper's claim does not hold on this sweep: on every counted action metric ({', '.join(fails)}) "
                f"better reconstruction goes with better actions (interval above {ALIGNED}).{at}")
    parts = [f"holds on {', '.join(holds)}" if holds else "", f"does not hold on {', '.join(fails)}" if fails else "",
             f"is inconclusive on {', '.join(open_)}" if open_ else ""]
    return f"The paper's claim {'; '.join(p for p in parts if p)}.{at}"
