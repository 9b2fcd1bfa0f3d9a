"""The paper's claims as checkable orderings, and a verdict per claim across seeds.

A claim is `ROWS OP ROWS [OP ROWS ...] on METRIC`, OP one of `>` or `<` (one kind per claim), ROWS one row or a
comma list of rows, e.g. `at > add, concat, xattn, adaln on util/U@15` or `act_lam < baseline < mformer on
probe/mse`. It compares the rows' means over seeds: every row of a group against every row of the next.

A claim is first guarded: it is not tested when one of its rows did not run, or is at chance on the claim's metric
family (zoo.analysis.chance), since a row that learned nothing says nothing about the part it ablates. Then it is an
intersection-union test. Each pair (a OP b) gets a one-sided Welch t-test across seeds. The claim holds when every
pair is significant at ALPHA (the test of "all pairs hold" then has level ALPHA with no correction within the claim)
and its weakest pair's p survives Holm's correction across the sweep file's claims. It does not hold when some pair
is significantly reversed at ALPHA / k (Bonferroni over its k pairs). Otherwise it is inconclusive, as it is with
fewer than MIN_SEEDS seeds on a row, seeds that agree exactly on a stochastic metric, or a metric no trial logged.
Only metrics the registry declares deterministic (params, FLOPs) are decided by the sign.
"""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pandas as pd
from scipy import stats

from registry import ConfigError
from zoo.analysis.chance import RULE, at_chance
from zoo.analysis.facts import MetricFacts
from zoo.analysis.power import POWER, detectable_d, holm
from zoo.metrics.keys import metric_key
from zoo.sweep.names import trial_params

ALPHA, MIN_SEEDS = 0.05, 3
HOLDS, FAILS, INCONCLUSIVE, NOT_TESTED = "holds", "does not hold", "inconclusive", "not tested"
VERDICTS = (HOLDS, FAILS, INCONCLUSIVE, NOT_TESTED)
TEST = (f"{RULE} Otherwise, one-sided Welch t-test per pair of rows across seeds: a claim holds when every pair has "
        f"p < {ALPHA} and its weakest pair's p stays under {ALPHA} after Holm's correction across the claims of its "
        f"sweep, does not hold when some pair is reversed at p < {ALPHA}/k (k pairs), and is inconclusive otherwise "
        f"or with fewer than {MIN_SEEDS} seeds a row. Metrics the registry declares deterministic (params, FLOPs, "
        "peak memory) are decided by the sign of the difference. Δ: the difference of means in the claimed "
        f"direction; d: Cohen's d; detectable d: the smallest d the seeds detect with {POWER:.0%} power at "
        f"p < {ALPHA} (about 2.5 for 3 seeds a row: only large effects can show).")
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
    d: float         # Cohen's d of that difference (pooled std); inf for a deterministic metric
    t: float
    p: float         # one-sided p of the claimed direction
    p_reverse: float
    n: tuple[int, int]


@dataclasses.dataclass
class Verdict:
    claim: Claim
    verdict: str
    reason: str
    pairs: list[Pair]
    p_holm: float | None = None  # the weakest pair's p, Holm-adjusted across the claims of its sweep file

    @property
    def weakest(self) -> Pair | None:
        return max(self.pairs, key=lambda p: (p.p, -p.d, -p.diff)) if self.pairs else None  # ties: the smallest margin

    @property
    def detectable(self) -> float | None:
        """The smallest d its seeds could detect (80 % power at ALPHA); None when not tested by a t-test."""
        w = self.weakest
        return None if w is None or math.isnan(w.t) else detectable_d(*w.n, alpha=ALPHA)

    def statistic(self) -> str:
        w = self.weakest
        if w is None or self.verdict == NOT_TESTED:
            return self.reason
        n = "" if len(self.pairs) == 1 else f"weakest of {len(self.pairs)} pairs: {w.a} vs {w.b}, "
        if math.isnan(w.t):
            return f"{n}Δ = {w.diff:+.3g}, {self.reason} (n = {w.n[0]}, {w.n[1]})"
        holm_p = f", Holm p = {_p(self.p_holm)}" if self.p_holm is not None else ""
        return (f"{n}Δ = {w.diff:+.3g}, d = {w.d:.2f}, t = {w.t:.2f}, p = {_p(w.p)}{holm_p} (n = {w.n[0]}, {w.n[1]}; "
                f"detectable d ≥ {self.detectable:.1f})")


def _p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-4 else "<1e-4"


def compare(x: np.ndarray, y: np.ndarray, op: str, deterministic: bool = False) -> tuple[float, ...]:
    """(diff, d, t, p, p_reverse) for the claim mean(x) OP mean(y), one-sided Welch. A deterministic metric (declared
    in the metric registry: params, FLOPs) is decided by the sign of the difference, with t = NaN."""
    sign = 1.0 if op == ">" else -1.0
    diff = sign * (x.mean() - y.mean())
    if deterministic:
        diff = 0.0 if math.isclose(x.mean(), y.mean(), rel_tol=1e-9, abs_tol=0) else diff
        return diff, math.copysign(math.inf, diff) if diff else 0.0, math.nan, float(diff <= 0), float(diff >= 0)
    pooled = math.sqrt(((len(x) - 1) * x.var(ddof=1) + (len(y) - 1) * y.var(ddof=1)) / (len(x) + len(y) - 2))
    if pooled <= 1e-12 * max(abs(x.mean()), abs(y.mean()), 1.0):  # seeds that agree on a stochastic metric
        return diff, math.nan, math.nan, 1.0, 1.0
    t, p = stats.ttest_ind(x, y, equal_var=False, alternative="greater" if op == ">" else "less")
    return diff, diff / pooled, sign * float(t), float(p), 1.0 - float(p)


def chance_rows(claim: Claim, runs: pd.DataFrame, names: dict[str, str], facts: MetricFacts) -> list[str]:
    """One line per row of the claim at chance on its metric family (zoo.analysis.chance), or whose chance cannot
    be told; empty when every row learned, or the metric has no chance reference (losses, params, FLOPs)."""
    ref = facts.chance_of(claim.metric)
    if ref is None:
        return []
    out = []
    for row in (r for g in claim.groups for r in g):
        low, text = at_chance(runs[runs["config"] == names.get(row, row)], ref)
        if low is None or low:
            out.append(f"{row} {'at chance' if low else 'unknown'}: {text}")
    return out


def judge(claim: Claim, runs: pd.DataFrame, facts: MetricFacts, alpha: float = ALPHA,
          names: dict[str, str] | None = None) -> Verdict:
    """`runs`: one row per trial with a `config` column (the table row) and metric columns as MLflow logs them;
    `facts`: the metric registry's chance references and which metrics are deterministic (zoo.metrics.FACTS);
    `names`: a claim's row name -> its `config` label (row_names), when they differ."""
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
    pairs = [Pair(a, b, *compare(values[a], values[b], claim.op, fixed), (len(values[a]), len(values[b])))
             for a, b in claim.pairs]
    if fixed:
        reason = "deterministic metric (the metric registry says so): the sign decides"
    elif any(math.isnan(p.t) for p in pairs):
        return Verdict(claim, INCONCLUSIVE, "no spread across the seeds of a stochastic metric: Welch's test is "
                                            "undefined", pairs)
    reversed_ = [p for p in pairs if p.p_reverse < alpha / len(pairs)]
    if reversed_:
        w = min(reversed_, key=lambda p: p.p_reverse)
        return Verdict(claim, FAILS, f"{w.a} vs {w.b} reversed (p = {_p(w.p_reverse)} < {alpha}/{len(pairs)})", pairs)
    if all(p.p < alpha for p in pairs):
        return Verdict(claim, HOLDS, reason if fixed else f"every pair p < {alpha}", pairs)
    return Verdict(claim, INCONCLUSIVE, reason if fixed else f"not significant at α = {alpha}", pairs)


def judge_report(report: dict, runs: pd.DataFrame, facts: MetricFacts, alpha: float = ALPHA) -> list[Verdict]:
    """Every claim of a sweep's report block (as logged), against its trials (`config` names each row). A claim
    holds only if its weakest pair's p survives Holm's correction across the file's tested claims."""
    names = row_names(list(dict.fromkeys(runs["config"]))) if "config" in runs else {}
    verdicts = [judge(parse(text), runs, facts, alpha, names) for text in report.get("claims") or []]
    tested = [v for v in verdicts if v.pairs and v.weakest is not None and not math.isnan(v.weakest.t)]
    for v, adjusted in zip(tested, holm([v.weakest.p for v in tested]), strict=True):
        v.p_holm = adjusted
        if v.verdict == HOLDS and adjusted >= alpha:
            v.verdict, v.reason = INCONCLUSIVE, f"p < {alpha}, but not after Holm's correction over {len(tested)} claims"
    return verdicts
