"""Does reconstruction rank action quality? The reconstruction-action mismatch of paper Fig. 1, between presets.

One metric per action family is compared with val/rec_loss: the probe (probe/mse; each other probed dataset,
probe/<data>/mse, is a family of its own), utilization (the U@h the sweep's table names, else its longest horizon)
and planning (planning/aggregate_norm). probe/r2 is not counted beside probe/mse: on one test set it is the same
ranking. Rollout feature MSE (rollout/mse@k) is a multi-step reconstruction error, so it is shown apart.

The claim is about models, so the unit is the preset: alignment is Spearman's ρ between the presets' MEAN
reconstruction loss and their mean metric, signed so that +1 means a lower reconstruction loss goes with better
actions. Seeds are not independent draws of a preset's quality: pooling them lets seed noise pull ρ toward 0, which
would make "reconstruction does not predict" come out by itself. Presets at chance on the metric are dropped (noise
ranked against noise shows nothing).

The test is one-sided against ALIGNED (0.5, our margin; the paper states none), on Fisher's z of ρ with Bonett and
Wright's standard error. The claim holds on a metric when ρ is significantly below ALIGNED x sqrt(r_rec r_metric),
r the reliability of the preset means (1 - seed variance of a mean / variance between the means): seed noise
shrinks ρ by about that factor, so the bar shrinks with it. It does not hold when ρ is significantly above ALIGNED
(noise only makes that harder). Both decisions of every counted metric are one Holm family. With fewer than
MIN_PRESETS presets there is no verdict: the alignment is reported with its interval and the presets a decision
would need at the observed ρ.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd

from zoo.analysis.chance import Chance, at_chance
from zoo.analysis.facts import NO_FACTS, MetricFacts
from zoo.analysis.power import holm

# scipy.stats is imported in the functions that use it: ~1 s that a sweep's validation and a table without
# claims never need

REC = "val/rec_loss"
ALIGNED = 0.5
ALPHA = 0.05
MIN_PRESETS = 8
HOLDS, FAILS, INCONCLUSIVE, DESCRIPTIVE = "holds", "does not hold", "inconclusive", "descriptive"
PROBE = re.compile(r"^probe/(\w+/)?mse$")
UTIL = re.compile(r"^util/U_(\d+)$")
ROLLOUT = re.compile(r"^rollout/mse_([2-9]|\d\d+)$")  # one step is the reconstruction itself
PLANNING = "planning/aggregate_norm"
RULE = (f"alignment: Spearman ρ between the presets' mean {REC} and their mean metric (presets at chance on the "
        "metric dropped), signed so that +1 means a lower reconstruction loss goes with better actions; interval: "
        f"one-sided {1 - ALPHA:.0%} bounds on Fisher's z. Our margin, not the paper's: the claim holds on a metric "
        f"when ρ is significantly below {ALIGNED} (the bar scaled down by the preset means' reliability, since seed "
        f"noise shrinks ρ), does not hold when significantly above {ALIGNED}, both decisions of every metric in one "
        f"Holm family at {ALPHA}; with fewer than {MIN_PRESETS} presets the alignment is descriptive, with the "
        "presets a decision would need.")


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
    from scipy import stats
    rho = stats.spearmanr(rec, metric).statistic
    return float(-rho if higher_is_better else rho)


def reliability(values: pd.Series, presets: pd.Series) -> float:
    """How much of the spread of the preset means is the presets', not their seeds': 1 - (mean seed variance / seeds
    a preset) / variance of the means, in [0, 1]; 1 with one seed a preset (nothing to tell it by)."""
    groups = values.groupby(presets.to_numpy())
    means, n = groups.mean(), groups.count()
    if (n < 2).any() or len(means) < 2:
        return 1.0
    between = float(means.var(ddof=1))
    noise = float((groups.var(ddof=1) / n).mean())
    return float(np.clip(1 - noise / between, 0.0, 1.0)) if between > 0 else 0.0


def z_se(rho: float, presets: int) -> float:
    """Bonett and Wright's standard error of Fisher's z for Spearman's ρ."""
    return math.sqrt((1 + rho**2 / 2) / (presets - 3))


def _z(r: float) -> float:
    return math.atanh(float(np.clip(r, -0.999999, 0.999999)))


def decision_ps(rho: float, presets: int, shrink: float) -> tuple[float, float]:
    """(p of "holds": ρ below ALIGNED x shrink, p of "does not hold": ρ above ALIGNED), one-sided on Fisher's z."""
    from scipy import stats
    if presets <= 3:
        return 1.0, 1.0
    se = z_se(rho, presets)
    p_holds = float(stats.norm.cdf((_z(rho) - _z(ALIGNED * shrink)) / se)) if shrink > 0 else 1.0
    return p_holds, float(stats.norm.sf((_z(rho) - _z(ALIGNED)) / se))


def bounds(rho: float, presets: int, alpha: float = ALPHA) -> tuple[float, float]:
    """One-sided (1 - alpha) lower and upper bounds of ρ on Fisher's z; (-1, 1) with 3 presets or fewer."""
    from scipy import stats
    if presets <= 3:
        return -1.0, 1.0
    q = stats.norm.ppf(1 - alpha) * z_se(rho, presets)
    return math.tanh(_z(rho) - q), math.tanh(_z(rho) + q)


def presets_needed(rho: float, shrink: float, alpha: float = ALPHA) -> int | None:
    """Presets for the one-sided test at `alpha` to decide at the observed ρ (either way); None when ρ sits between
    the two bars, where no number of presets decides."""
    from scipy import stats
    q = stats.norm.ppf(1 - alpha)
    gaps = [_z(rho) - _z(ALIGNED), _z(ALIGNED * shrink) - _z(rho) if shrink > 0 else 0.0]
    gap = max(gaps)
    if gap <= 0:
        return None
    return max(4, math.ceil(3 + (1 + rho**2 / 2) * (q / gap) ** 2))


def preset_means(trials: pd.DataFrame, metric: str) -> pd.DataFrame:
    return trials.groupby("config", sort=False)[[REC, metric]].mean()


def _off_chance(trials: pd.DataFrame, ref: Chance | None) -> tuple[list[str], list[str]]:
    """(presets kept, presets at chance on the metric); every preset is kept when the metric has no reference or
    its chance cannot be told."""
    keep, dropped = [], []
    for preset, rows in trials.groupby("config", sort=False):
        low = at_chance(rows, ref)[0] if ref is not None else None
        (dropped if low else keep).append(preset)
    return keep, dropped


def mismatch(runs: pd.DataFrame, facts: MetricFacts = NO_FACTS, named: list[str] = ()) -> pd.DataFrame:
    """One row per action metric (counted) and per rollout horizon (shown apart): n trials, presets kept and
    dropped, the alignment of the preset means, its one-sided bounds, the reliabilities, the verdict and its reason.
    `runs`: one row per trial, a `config` column naming its preset; `facts`: the metric registry's chance references
    and directions (zoo.metrics.FACTS)."""
    rows = []
    if REC not in runs:
        return pd.DataFrame(rows)
    counted = action_metrics(runs.columns, named)
    for metric in counted + sorted(c for c in runs.columns if ROLLOUT.match(c)):
        ref = facts.chance_of(metric)
        columns = dict.fromkeys(["config", REC, metric, *_references(runs, ref)])
        trials = runs[list(columns)].dropna(subset=[REC, metric])
        if len(trials) < 3 or trials[REC].nunique() < 2 or trials[metric].nunique() < 2:
            continue
        keep, dropped = _off_chance(trials, ref) if metric in counted else (list(trials["config"].unique()), [])
        kept = trials[trials["config"].isin(keep)]
        means = preset_means(kept, metric) if len(keep) else pd.DataFrame(columns=[REC, metric])
        higher = facts.higher_is_better(metric)
        point = rank_alignment(means[REC], means[metric], higher) if len(means) >= 3 else math.nan
        shrink = math.sqrt(reliability(kept[REC], kept["config"]) * reliability(kept[metric], kept["config"])) \
            if len(keep) >= 2 else 0.0
        low, high = bounds(point, len(means)) if math.isfinite(point) else (math.nan, math.nan)
        row = {"metric": metric, "n": len(trials), "presets": len(means), "dropped": ", ".join(dropped),
               "alignment": point, "low": low, "high": high, "shrink": shrink, "counted": metric in counted,
               "at_chance": metric in counted and not keep, "p_holds": math.nan, "p_fails": math.nan}
        if metric not in counted:
            row.update(counted=False, verdict="not counted",
                       reason="a multi-step feature reconstruction error, not an action metric")
        elif len(means) < 3 or not math.isfinite(point):
            row.update(counted=False, verdict="not counted", reason=(
                f"at chance: {len(dropped)} of {len(dropped) + len(keep)} presets at chance on the metric, "
                "too few left to rank" if dropped else "fewer than 3 presets with a spread to rank"))
        else:
            row["p_holds"], row["p_fails"] = decision_ps(point, len(means), shrink)
        rows.append(row)
    table = pd.DataFrame(rows)
    return _decide(table) if len(table) else table


def _decide(table: pd.DataFrame) -> pd.DataFrame:
    """Holm over both decisions of every metric with MIN_PRESETS presets or more; the rest descriptive."""
    decided = table.index[table["counted"] & (table["presets"] >= MIN_PRESETS)]
    adjusted = holm(list(table.loc[decided, "p_holds"]) + list(table.loc[decided, "p_fails"]))
    table["p_holds_holm"], table["p_fails_holm"] = math.nan, math.nan
    table.loc[decided, "p_holds_holm"] = adjusted[:len(decided)]
    table.loc[decided, "p_fails_holm"] = adjusted[len(decided):]
    for i in table.index[table["counted"]]:
        r = table.loc[i]
        dropped = f"; dropped at chance: {r.dropped}" if r.dropped else ""
        shown = f"ρ of means {r.alignment:+.2f}, bounds [{r.low:+.2f}, {r.high:+.2f}], bar {ALIGNED * r.shrink:.2f}"
        if i not in decided:
            need = presets_needed(r.alignment, r.shrink)
            table.loc[i, "verdict"] = DESCRIPTIVE
            table.loc[i, "reason"] = (f"descriptive, {r.presets} presets (a verdict needs {MIN_PRESETS}): {shown}; "
                                      + (f"a decision would need ≈ {need} presets" if need else
                                         "no number of presets decides at this ρ") + dropped)
        elif r.p_holds_holm < ALPHA:
            table.loc[i, ["verdict", "reason"]] = HOLDS, (f"small: {shown}, Holm p = {r.p_holds_holm:.2g} "
                                                           f"(the claim holds){dropped}")
        elif r.p_fails_holm < ALPHA:
            table.loc[i, ["verdict", "reason"]] = FAILS, (f"aligned above {ALIGNED}: {shown}, Holm p = "
                                                           f"{r.p_fails_holm:.2g} (the claim does not hold){dropped}")
        else:
            table.loc[i, ["verdict", "reason"]] = INCONCLUSIVE, (f"inconclusive: {shown}, Holm p = "
                                                                  f"{min(r.p_holds_holm, r.p_fails_holm):.2g}"
                                                                  f"{dropped}")
    return table


def _references(runs: pd.DataFrame, ref: Chance | None) -> list[str]:
    if ref is None:
        return []
    refs = [ref, ref.learned_on]
    return [r for c in refs for r in dict.fromkeys((c.value, c.chance, c.ceiling)) if isinstance(r, str) and r in runs]


def conclusion(table: pd.DataFrame) -> str:
    """The sweep's answer in one sentence, from the counted action metrics."""
    if not len(table):
        return (f"Not enough data to test the paper's claim: it needs {REC} and an action metric on 3 or more "
                "trials.")
    counted = table[table["counted"]]
    chance = list(table.loc[table["at_chance"], "metric"])
    at = f" Not counted, at chance on every preset: {', '.join(chance)}." if chance else ""
    if not len(counted):
        return ("Not tested: no action metric is off chance on enough presets, so there is no action quality for "
                f"reconstruction to rank.{at}")
    states = counted["verdict"]
    if (states == DESCRIPTIVE).all():
        return (f"No verdict: fewer than {MIN_PRESETS} presets off chance on every counted metric, so the alignment "
                f"is descriptive (each row says how many presets a decision would need).{at}")
    groups = {s: list(counted.loc[states == s, "metric"]) for s in (HOLDS, FAILS, INCONCLUSIVE, DESCRIPTIVE)}
    if len(groups[HOLDS]) == len(counted):
        return (f"The paper's claim holds on this sweep: on every counted action metric ({', '.join(groups[HOLDS])}) "
                f"the presets' alignment is significantly below {ALIGNED}.{at}")
    if len(groups[FAILS]) == len(counted):
        return (f"The paper's claim does not hold on this sweep: on every counted action metric "
                f"({', '.join(groups[FAILS])}) better reconstruction goes with better actions (above {ALIGNED}).{at}")
    words = {HOLDS: "holds on", FAILS: "does not hold on", INCONCLUSIVE: "is inconclusive on",
             DESCRIPTIVE: "has no verdict (too few presets) on"}
    parts = [f"{words[s]} {', '.join(m)}" for s, m in groups.items() if m]
    return f"The paper's claim {'; '.join(parts)}.{at}"
