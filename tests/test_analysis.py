"""zoo.analysis: the learned-row guard, deterministic metrics, Holm and power, and the mismatch interval, each rule on
synthetic trials with a known outcome; the mismatch verdict's error rates by simulation."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from zoo.analysis.claims import HOLDS as CLAIM_HOLDS
from zoo.analysis.claims import INCONCLUSIVE as CLAIM_INCONCLUSIVE
from zoo.analysis.claims import NOT_TESTED, judge, judge_report, parse
from zoo.analysis.mismatch import FAILS, HOLDS, INCONCLUSIVE, interval, mismatch, verdict
from zoo.analysis.power import detectable_d, holm
from zoo.metrics import FACTS, chance_of, is_deterministic


def _runs(rows: dict[str, dict[str, list[float]]]) -> pd.DataFrame:
    """{config: {metric: [one value per seed]}} -> one row per trial."""
    out = []
    for config, metrics in rows.items():
        for i in range(len(next(iter(metrics.values())))):
            out.append({"config": config, **{k: v[i] for k, v in metrics.items()}})
    return pd.DataFrame(out)


def test_a_claim_with_a_row_at_chance_is_not_tested():
    runs = _runs({"baseline": {"probe/mse": [0.23, 0.23, 0.24], "probe/r2": [0.0, -0.01, 0.01],
                               "probe/r2_random_idm": [0.02, 0.01, 0.02]},
                  "baseline_aq": {"probe/mse": [0.05, 0.04, 0.06], "probe/r2": [0.8, 0.85, 0.75],
                                  "probe/r2_random_idm": [0.4, 0.45, 0.4]}})
    v = judge(parse("baseline_aq < baseline on probe/mse"), runs, FACTS)
    assert v.verdict == NOT_TESTED and not v.pairs
    assert v.reason.startswith("baseline at chance: probe/r2 0 against probe/r2_random_idm 0.0167")
    runs.loc[runs["config"] == "baseline", "probe/r2"] = [0.5, 0.45, 0.55]  # now it learned: tested
    assert judge(parse("baseline_aq < baseline on probe/mse"), runs, FACTS).verdict == CLAIM_HOLDS
    runs.loc[runs["config"] == "baseline", "probe/r2"] = [0.5, 0.0, 0.55]  # learned on 2 of 3 seeds: not enough
    v = judge(parse("baseline_aq < baseline on probe/mse"), runs, FACTS)
    assert v.verdict == NOT_TESTED and "1 of 3 seeds under 10%" in v.reason
    no_reference = runs.drop(columns="probe/r2_random_idm")
    assert judge(parse("baseline_aq < baseline on probe/mse"), no_reference, FACTS).verdict == NOT_TESTED


def test_chance_is_declared_per_family_in_the_metric_registry():
    assert chance_of("probe/pusht/mse").chance == "probe/pusht/r2_random_idm"
    assert (chance_of("util/U@8").chance, chance_of("util/U_8").ceiling) == (0.0, 100.0)
    assert chance_of("planning/success_shapes-reach").ceiling == "planning/sim_success_shapes-reach"
    assert chance_of("val/rec_loss") is None and chance_of("eff/gflops_per_frame") is None
    assert is_deterministic("eff/gflops_per_frame") and is_deterministic("eff/params_trainable")
    assert not is_deterministic("eff/frames_per_s") and not is_deterministic("planning/success_shapes-reach")


def test_planning_at_random_actions_level_is_not_tested_and_agreeing_seeds_are_not_a_zero_p():
    # 10 episodes a seed: [10, 10, 10] against [0, 0, 0] used to "hold" with p = 0 through the zero-spread rule
    key = "planning/success_shapes-reach"
    runs = _runs({"act_lam": {key: [10.0] * 3, f"{key}_random_actions": [0.0] * 3,
                              "planning/sim_success_shapes-reach": [50.0] * 3},
                  "baseline": {key: [0.0] * 3, f"{key}_random_actions": [0.0] * 3,
                               "planning/sim_success_shapes-reach": [50.0] * 3}})
    v = judge(parse(f"act_lam > baseline on {key}"), runs, FACTS)
    assert v.verdict == NOT_TESTED and v.reason.startswith("baseline at chance")
    runs.loc[runs["config"] == "baseline", key] = 8.0  # both off chance, seeds in exact agreement
    v = judge(parse(f"act_lam > baseline on {key}"), runs, FACTS)
    assert v.verdict == CLAIM_INCONCLUSIVE and "no spread" in v.reason
    fixed = _runs({"a": {"eff/gflops_per_frame": [1.0] * 3}, "b": {"eff/gflops_per_frame": [2.0] * 3}})
    assert judge(parse("a < b on eff/gflops_per_frame"), fixed, FACTS).verdict == CLAIM_HOLDS  # declared deterministic


def test_holm_across_a_files_claims_and_the_detectable_effect():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5]
    rng = np.random.default_rng(0)
    rows = {"a": {"util/U_1": list(30 + rng.normal(size=3)), "util/U_8": list(30 + rng.normal(size=3))},
            "b": {"util/U_1": list(28.6 + rng.normal(size=3)), "util/U_8": list(28.4 + rng.normal(size=3))}}
    runs = _runs(rows)
    single = [judge(parse(f"a > b on util/U@{h}"), runs, FACTS) for h in (1, 8)]
    both = judge_report({"claims": ["a > b on util/U@1", "a > b on util/U@8"]}, runs, FACTS)
    raw = [v.weakest.p for v in single]
    assert [v.p_holm for v in both] == pytest.approx(holm(raw))
    for alone, corrected in zip(single, both):
        if alone.verdict == CLAIM_HOLDS and corrected.p_holm >= 0.05:
            assert corrected.verdict == CLAIM_INCONCLUSIVE and "Holm" in corrected.reason
    assert "detectable d ≥ 2.5" in both[0].statistic()


def test_detectable_d_has_the_power_it_claims():
    d = detectable_d(3, 3)
    assert 2.3 < d < 2.6 and detectable_d(10, 10) < 1.2
    rng = np.random.default_rng(0)
    x, y = rng.normal(d, 1, size=(20000, 3)), rng.normal(0, 1, size=(20000, 3))
    power = (stats.ttest_ind(x, y, axis=1, alternative="greater").pvalue < 0.05).mean()
    assert power == pytest.approx(0.8, abs=0.02)


def _draw(rng, presets: int, rho: float, seeds: int = 3, noise: float = 0.3):
    """rec loss and a lower-is-better action metric: per-preset values with rank correlation rho, plus seed noise."""
    r = 2 * np.sin(np.pi * rho / 6)  # the Pearson correlation of a bivariate normal with Spearman's rho = rho
    latent = rng.multivariate_normal([0, 0], [[1, r], [r, 1]], size=presets)
    rec = np.repeat(latent[:, 0], seeds) + noise * rng.normal(size=presets * seeds)
    act = np.repeat(latent[:, 1], seeds) + noise * rng.normal(size=presets * seeds)
    return rec, act, np.repeat(np.arange(presets), seeds)


def _holds_rate(presets: int, rho: float, draws: int = 500) -> float:
    rng = np.random.default_rng(1)
    out = []
    for _ in range(draws):
        rec, act, groups = _draw(rng, presets, rho)
        low, high = interval(rec, act, groups, False, draws=1000, seed=int(rng.integers(2**31)))
        out.append(verdict(low, high, presets) == HOLDS)
    return float(np.mean(out))


def test_mismatch_says_holds_rarely_when_reconstruction_does_predict_actions():
    assert _holds_rate(presets=6, rho=0.6) <= 0.05


def test_mismatch_says_holds_in_most_draws_when_there_is_no_correlation():
    assert _holds_rate(presets=20, rho=0.0) > 0.5


@pytest.mark.parametrize("sign, expected", [(1.0, FAILS), (-1.0, HOLDS), (0.0, INCONCLUSIVE)])
def test_mismatch_verdicts_on_known_outcomes(sign, expected):
    rng = np.random.default_rng(0)
    presets = np.repeat([f"p{i}" for i in range(10)], 3)
    rec = np.repeat(np.arange(10.0), 3) + 0.1 * rng.normal(size=30)
    # aligned: lower rec, lower probe MSE; inverted: the opposite; none on 4 presets: too few to tell
    mse = sign * rec + 0.1 * rng.normal(size=30) + 20
    runs = pd.DataFrame({"config": presets, "val/rec_loss": rec, "probe/mse": mse})
    if sign == 0.0:
        runs = runs[runs["config"].isin(["p0", "p1", "p2"])]
    row = mismatch(runs, FACTS).set_index("metric").loc["probe/mse"]
    assert row.verdict == expected, row.reason
