"""The paper's claims as checkable orderings, and a verdict per claim across seeds.

A claim is `ROWS OP ROWS [OP ROWS ...] on METRIC`, OP one of `>` or `<` (one kind per claim), ROWS one row or a
comma list of rows, e.g. `at > add, concat, xattn, adaln on util/U@15` or `act_lam < baseline < mformer on
probe/mse`. It compares the rows' means over seeds: every row of a group against every row of the next.

A claim is first guarded (zoo.analysis.chance): it is not tested when one of its rows did not run, has not learned
on its metric family's primary metric, or is claimed better but sits at chance on the claim's own metric. Then each
pair (a OP b) gets a one-sided Welch t-test across seeds. Every claim is two directional decisions: "holds" (every
pair significant; an intersection-union test, so its p is its weakest pair's) and "does not hold" (some pair
reversed; its p is the smallest reversed p times the k pairs). All decisions of a sweep file are one Holm family, so
the file's family-wise error covers both kinds (for one pair this is Holm over two-sided tests). Inconclusive
otherwise, as with fewer than MIN_SEEDS seeds on a row, seeds that agree exactly on a stochastic metric, or a metric
no trial logged. Only metrics the registry declares deterministic (params, FLOPs) are decided by the sign.
"""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pandas as pd

from registry import ConfigError
from zoo.analysis.chance import RULE, Chance, at_chance
from zoo.analysis.facts import MetricFacts
from zoo.analysis.power import (
    POWER,
    detectable_d,
    hedges_g,
    holm,
    per_pair_power,
    probability_of_improvement,
    seeds_needed,
)
from zoo.store.keys import metric_key, metric_name
from zoo.store.names import trial_params

# scipy.stats is imported in the functions that use it: ~1 s that a sweep's validation and a table without
# claims never need

ALPHA, MIN_SEEDS = 0.05, 3
HOLDS, FAILS, INCONCLUSIVE, NOT_TESTED = "holds", "does not hold", "inconclusive", "not tested"
VERDICTS = (HOLDS, FAILS, INCONCLUSIVE, NOT_TESTED)
TEST = (f"{RULE} Otherwise, one-sided Welch t-test per pair of rows across seeds. Each claim is two decisions, "
        f"holds (every pair p < {ALPHA}; the claim's p is its weakest pair's) and does not hold (some pair reversed; "
        "its p is the smallest reversed p times the claim's k pairs), and every decision of a sweep file goes "
        f"through one Holm family at {ALPHA} (for one pair, Holm over two-sided tests); inconclusive otherwise or with "
        f"fewer than {MIN_SEEDS} seeds a row. Metrics the registry declares deterministic (params, FLOPs, peak "
        "memory) are decided by the sign of the difference. Δ: the difference of means in the claimed direction; "
        "g: Hedges' g (Cohen's d with the small-sample correction); detectable g: the smallest g the test as run "
        f"detects with {POWER:.0%} power (each of the k pairs at Holm's strictest level, {ALPHA}/decisions, and all "
        "k together); for an inconclusive claim, the seeds a row would need for that power at the smallest observed "
        "g of its pairs, and P(improvement), the probability that a seed of the better row beats one of the other "
        "in its weakest pair (rliable's).")
FORM = "write it as 'A > B on METRIC' (or A < B < C, or A > B, C: rows as in the table, one metric)"


@dataclasses.dataclass(frozen=True)
class Claim:
    text: str
    groups: tuple[tuple[str, ...], ...]  # rows, in the claimed order
    op: str                              # ">" or "<"
    metric: str

    @property
    def pairs(self) -> list[tuple[str, str]]:
        """(a, b) with a OP b claimed."""
        return [(a, b) for g, h in zip(self.groups, self.groups[1:]) for a in g for b in h]


def parse(text: str, where: str = "claim") -> Claim:
    head, sep, metric = str(text).rpartition(" on ")
    metric = metric.strip()
    if not sep or not head.strip() or not metric or " " in metric:
        raise ConfigError(f"{where}='{text}' names no metric: {FORM}")
    ops = set(re.findall(r"[<>]", head))
    if not ops:
        raise ConfigError(f"{where}='{text}' has no > or <: {FORM}")
    if len(ops) > 1:
        raise ConfigError(f"{where}='{text}' mixes > and <: write the order one way, e.g. A > B > C")
    op = ops.pop()
    groups = tuple(tuple(r.strip() for r in part.split(",")) for part in head.split(op))
    if any(not r for g in groups for r in g):
        raise ConfigError(f"{where}='{text}' has an empty row around '{op}' or ',': {FORM}")
    rows = [r for g in groups for r in g]
    if len(set(rows)) < len(rows):
        raise ConfigError(f"{where}='{text}' names a row twice: each row once")
    return Claim(str(text), groups, op, metric)


def row_names(labels: list[str]) -> dict[str, str]:
    """What a claim or the paper block may call each table row: its label ('fdm=at') and, when its grid point has one
    key, that key's value ('at'); -> the label."""
    names = {}
    for label in labels:
        names[label] = label
        params = trial_params(label)
        if len(params) == 1:
            names.setdefault(next(iter(params.values())), label)
    return names


def resolve(row: str, names: dict[str, str], where: str) -> str:
    from registry import closest

    if row not in names:
        raise ConfigError(f"{where}: unknown row '{row}': {closest(row, names)}")
    return names[row]


# ------------------------------------------------------------------------------------------------------------ verdict
@dataclasses.dataclass
class Pair:
    a: str
    b: str
    diff: float      # mean(a) - mean(b), signed so that > 0 is the claimed direction
    d: float         # Hedges' g of that difference (pooled std, small-sample corrected); inf for a deterministic metric
    t: float
    p: float         # one-sided p of the claimed direction
    p_reverse: float
    n: tuple[int, int]
    improvement: float = math.nan  # P(a seed of a beats a seed of b in the claimed direction)


@dataclasses.dataclass
class Verdict:
    claim: Claim
    verdict: str
    reason: str
    pairs: list[Pair]
    p_holm: float | None = None     # the holds decision's p (weakest pair), Holm-adjusted across the file's decisions
    p_reverse_holm: float | None = None  # the does-not-hold decision's p (k x smallest reversed p), Holm-adjusted
    decisions: int = 2              # the size of the Holm family it was judged in

    @property
    def weakest(self) -> Pair | None:
        return max(self.pairs, key=lambda p: (p.p, -p.d, -p.diff)) if self.pairs else None  # ties: the smallest margin

    @property
    def tested(self) -> bool:
        return bool(self.pairs) and self.verdict != NOT_TESTED and not math.isnan(self.weakest.t)

    @property
    def p_reverse(self) -> float:
        """The does-not-hold decision's raw p: the smallest reversed p, Bonferroni over the claim's pairs."""
        return min(1.0, len(self.pairs) * min(p.p_reverse for p in self.pairs))

    @property
    def level(self) -> float:
        """The per-pair level the test as run needs in the worst case: Holm's first step."""
        return ALPHA / max(self.decisions, 1)

    @property
    def detectable(self) -> float | None:
        """The smallest g its seeds detect with POWER, all k pairs at Holm's strictest level; None when no t-test."""
        w = self.weakest
        if w is None or math.isnan(w.t):
            return None
        return detectable_d(*w.n, alpha=self.level, power=per_pair_power(len(self.pairs)))

    @property
    def seeds_needed(self) -> int | None:
        """Seeds a row for POWER at the smallest observed g of its pairs (the test as run); None: never."""
        if not self.tested:
            return None
        g = min(p.d for p in self.pairs)
        return seeds_needed(g, self.level, per_pair_power(len(self.pairs)))

    def statistic(self) -> str:
        w = self.weakest
        if w is None or self.verdict == NOT_TESTED:
            return self.reason
        n = "" if len(self.pairs) == 1 else f"weakest of {len(self.pairs)} pairs: {w.a} vs {w.b}, "
        if math.isnan(w.t):
            return f"{n}Δ = {w.diff:+.3g}, {self.reason} (n = {w.n[0]}, {w.n[1]})"
        holm_p = f", Holm p = {_p(self.p_holm)}" if self.p_holm is not None else ""
        reverse = (f"; reversal p = {_p(self.p_reverse)}, Holm p = {_p(self.p_reverse_holm)}"
                   if self.p_reverse_holm is not None and self.verdict != HOLDS else "")
        text = (f"{n}Δ = {w.diff:+.3g}, g = {w.d:.2f}, t = {w.t:.2f}, p = {_p(w.p)}{holm_p}{reverse} "
                f"(n = {w.n[0]}, {w.n[1]}; detectable g ≥ {self.detectable:.1f} with {len(self.pairs)} "
                f"pair{'s' if len(self.pairs) > 1 else ''} in {self.decisions} decisions)")
        if self.verdict == INCONCLUSIVE:
            need = self.seeds_needed
            text += (f"; needs ≈ {need} seeds a row" if need is not None else
                     "; no seed count reaches it (an observed effect against the claim, or too small)")
            text += f"; P(improvement) = {w.improvement:.2f}"
        return text


def _p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-4 else "<1e-4"


def compare(x: np.ndarray, y: np.ndarray, op: str, deterministic: bool = False) -> tuple[float, ...]:
    """(diff, g, t, p, p_reverse) for the claim mean(x) OP mean(y), one-sided Welch. A deterministic metric (declared
    in the metric registry: params, FLOPs) is decided by the sign of the difference, with t = NaN."""
    from scipy import stats
    sign = 1.0 if op == ">" else -1.0
    diff = sign * (x.mean() - y.mean())
    if deterministic:
        diff = 0.0 if math.isclose(x.mean(), y.mean(), rel_tol=1e-9, abs_tol=0) else diff
        return diff, math.copysign(math.inf, diff) if diff else 0.0, math.nan, float(diff <= 0), float(diff >= 0)
    pooled = math.sqrt(((len(x) - 1) * x.var(ddof=1) + (len(y) - 1) * y.var(ddof=1)) / (len(x) + len(y) - 2))
    if pooled <= 1e-12 * max(abs(x.mean()), abs(y.mean()), 1.0):  # seeds that agree on a stochastic metric
        return diff, math.nan, math.nan, 1.0, 1.0
    t, p = stats.ttest_ind(x, y, equal_var=False, alternative="greater" if op == ">" else "less")
    return diff, hedges_g(x, y, sign), sign * float(t), float(p), 1.0 - float(p)


def _same(a: Chance, b: Chance) -> bool:
    return (a.value, a.chance, a.ceiling) == (b.value, b.chance, b.ceiling)


def chance_rows(claim: Claim, runs: pd.DataFrame, names: dict[str, str], facts: MetricFacts) -> list[str]:
    """One line per reason the claim cannot be tested (zoo.analysis.chance): a row that has not learned on its
    family's primary metric (or whose learning cannot be told), or a row claimed better that is at chance on the
    claim's own metric; empty when the metric has no chance reference (losses, params, FLOPs). A row claimed worse at
    chance on the claimed metric is a measured outcome, not a reason."""
    ref = facts.chance_of(claim.metric)
    if ref is None:
        return []
    primary = ref.learned_on
    rows = [r for g in claim.groups for r in g]
    better = [r for g in claim.groups[:-1] for r in g]  # every group but the last is claimed better than the next
    out = []
    for row in rows:
        low, text = at_chance(runs[runs["config"] == names.get(row, row)], primary)
        if low is None or low:
            out.append(f"{row} {'has not learned' if low else 'unknown'} on {metric_name(primary.value)}: {text}")
    if not _same(ref, primary):
        for row in better:
            low, text = at_chance(runs[runs["config"] == names.get(row, row)], ref)
            if low is None or low:
                out.append(f"{row}, claimed better, {'at chance' if low else 'unknown'} on {metric_name(ref.value)}: {text}")
    return out


def judge(claim: Claim, runs: pd.DataFrame, facts: MetricFacts, alpha: float = ALPHA,
          names: dict[str, str] | None = None) -> Verdict:
    """One claim judged as a file of its own (its two decisions one Holm family): see judge_report.
    `runs`: one row per trial with a `config` column (the table row) and metric columns as MLflow logs them;
    `facts`: the metric registry's chance references and which metrics are deterministic (zoo.metrics.FACTS);
    `names`: a claim's row name -> its `config` label (row_names), when they differ."""
    return decide([measure(claim, runs, facts, names)], alpha)[0]


def measure(claim: Claim, runs: pd.DataFrame, facts: MetricFacts, names: dict[str, str] | None = None) -> Verdict:
    """The claim's guard and its pairs' tests, before any decision: NOT_TESTED or INCONCLUSIVE with the reason, or
    INCONCLUSIVE with its pairs for `decide`."""
    key = metric_key(claim.metric)
    names = names or {}
    labels = set(runs["config"]) if "config" in runs else set()
    absent = [r for g in claim.groups for r in g if names.get(r, r) not in labels]
    if absent:
        return Verdict(claim, NOT_TESTED, f"{', '.join(absent)} did not run in this sweep", [])
    if key not in runs or runs[key].isna().all():
        return Verdict(claim, INCONCLUSIVE, f"no trial logged {claim.metric}", [])
    values = {r: runs.loc[runs["config"] == names.get(r, r), key].dropna().to_numpy(float)
              for g in claim.groups for r in g}
    missing = [r for r, v in values.items() if len(v) == 0]
    if missing:
        return Verdict(claim, INCONCLUSIVE, f"no trial of {', '.join(missing)} logged {claim.metric}", [])
    if guard := chance_rows(claim, runs, names, facts):
        return Verdict(claim, NOT_TESTED, "; ".join(guard), [])
    few = [f"{r} ({len(v)})" for r, v in values.items() if len(v) < MIN_SEEDS]
    if few:
        return Verdict(claim, INCONCLUSIVE, f"fewer than {MIN_SEEDS} seeds: {', '.join(few)}", [])
    fixed = facts.is_deterministic(claim.metric)
    sign = 1.0 if claim.op == ">" else -1.0
    pairs = [Pair(a, b, *compare(values[a], values[b], claim.op, fixed), (len(values[a]), len(values[b])),
                  probability_of_improvement(values[a], values[b], sign))
             for a, b in claim.pairs]
    if fixed:
        verdict = HOLDS if all(p.p < 0.5 for p in pairs) else FAILS if any(p.p_reverse < 0.5 for p in pairs) else None
        return Verdict(claim, verdict or INCONCLUSIVE,
                       "deterministic metric (the metric registry says so): the sign decides", pairs)
    if any(math.isnan(p.t) for p in pairs):
        return Verdict(claim, INCONCLUSIVE, "no spread across the seeds of a stochastic metric: Welch's test is "
                                            "undefined", pairs)
    return Verdict(claim, INCONCLUSIVE, "to be decided", pairs)


def decide(verdicts: list[Verdict], alpha: float = ALPHA) -> list[Verdict]:
    """Every tested claim's two decisions (holds, does not hold) as one Holm family: a claim holds when every pair has
    p < alpha and its weakest pair's Holm-adjusted p < alpha; it does not hold when its reversal's Holm-adjusted p <
    alpha; inconclusive otherwise."""
    tested = [v for v in verdicts if v.tested]
    adjusted = holm([v.weakest.p for v in tested] + [v.p_reverse for v in tested])
    for i, v in enumerate(tested):
        v.decisions = 2 * len(tested)
        v.p_holm, v.p_reverse_holm = adjusted[i], adjusted[len(tested) + i]
        k = len(v.pairs)
        if all(p.p < alpha for p in v.pairs) and v.p_holm < alpha:
            v.verdict, v.reason = HOLDS, f"every pair p < {alpha}, the weakest under Holm over {v.decisions} decisions"
        elif v.p_reverse_holm < alpha:
            w = min(v.pairs, key=lambda p: p.p_reverse)
            v.verdict, v.reason = FAILS, (f"{w.a} vs {w.b} reversed (p = {_p(w.p_reverse)}, x{k} pairs, Holm p = "
                                          f"{_p(v.p_reverse_holm)} < {alpha} over {v.decisions} decisions)")
        elif all(p.p < alpha for p in v.pairs):
            v.verdict, v.reason = INCONCLUSIVE, f"p < {alpha}, but not after Holm's correction over {v.decisions} decisions"
        else:
            v.verdict, v.reason = INCONCLUSIVE, f"not significant at α = {alpha} after Holm over {v.decisions} decisions"
    return verdicts


def judge_report(report: dict, runs: pd.DataFrame, facts: MetricFacts, alpha: float = ALPHA) -> list[Verdict]:
    """Every claim of a sweep's report block (as logged), against its trials (`config` names each row), all of the
    file's decisions in one Holm family."""
    names = row_names(list(dict.fromkeys(runs["config"]))) if "config" in runs else {}
    return decide([measure(parse(text), runs, facts, names) for text in report.get("claims") or []], alpha)
