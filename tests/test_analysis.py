"""zoo.analysis: the learned-row guard, deterministic metrics, Holm and power, and the mismatch interval, each rule on
synthetic trials with a known outcome; the mismatch verdict's error rates by simulation."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from zoo.analysis.claims import FAILS as CLAIM_FAILS
from zoo.analysis.claims import HOLDS as CLAIM_HOLDS
from zoo.analysis.claims import INCONCLUSIVE as CLAIM_INCONCLUSIVE
from zoo.analysis.claims import NOT_TESTED, Pair, Verdict, decide, judge, judge_report, parse
from zoo.analysis.mismatch import (
    DESCRIPTIVE,
    FAILS,
    HOLDS,
    MIN_PRESETS,
    decision_ps,
    mismatch,
    presets_needed,
    reliability,
)
from zoo.analysis.power import detectable_d, hedges_g, holm, pair_power, probability_of_improvement, seeds_needed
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
    assert v.reason.startswith("baseline has not learned on probe/r2: probe/r2 0 against chance 0.0282")
    runs.loc[runs["config"] == "baseline", "probe/r2"] = [0.5, 0.45, 0.55]  # now it learned: tested
    assert judge(parse("baseline_aq < baseline on probe/mse"), runs, FACTS).verdict == CLAIM_HOLDS
    runs.loc[runs["config"] == "baseline", "probe/r2"] = [0.5, 0.0, 0.55]  # learned on 2 of 3 seeds: not enough
    v = judge(parse("baseline_aq < baseline on probe/mse"), runs, FACTS)
    assert v.verdict == NOT_TESTED and "1 of 3 seeds under 0.128" in v.reason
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
    agg = "planning/aggregate_norm"
    runs = _runs({"act_lam": {key: [10.0] * 3, f"{key}_random_actions": [0.0] * 3,
                              "planning/sim_success_shapes-reach": [50.0] * 3, agg: [20.0] * 3,
                              f"{agg}_random_actions": [0.0] * 3},
                  "baseline": {key: [0.0] * 3, f"{key}_random_actions": [0.0] * 3,
                               "planning/sim_success_shapes-reach": [50.0] * 3, agg: [0.0] * 3,
                               f"{agg}_random_actions": [0.0] * 3}})
    v = judge(parse(f"act_lam > baseline on {key}"), runs, FACTS)
    assert v.verdict == NOT_TESTED and v.reason.startswith("baseline has not learned on planning/aggregate_norm")
    runs.loc[runs["config"] == "baseline", [key, agg]] = 8.0, 20.0  # both learned, seeds in exact agreement
    v = judge(parse(f"act_lam > baseline on {key}"), runs, FACTS)
    assert v.verdict == CLAIM_INCONCLUSIVE and "no spread" in v.reason
    fixed = _runs({"a": {"eff/gflops_per_frame": [1.0] * 3}, "b": {"eff/gflops_per_frame": [2.0] * 3}})
    assert judge(parse("a < b on eff/gflops_per_frame"), fixed, FACTS).verdict == CLAIM_HOLDS  # declared deterministic


def test_holm_across_a_files_decisions_and_the_detectable_effect():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5]
    rng = np.random.default_rng(0)
    rows = {"a": {"util/U_1": list(30 + rng.normal(size=3)), "util/U_8": list(30 + rng.normal(size=3))},
            "b": {"util/U_1": list(28.6 + rng.normal(size=3)), "util/U_8": list(28.4 + rng.normal(size=3))}}
    runs = _runs(rows)
    single = [judge(parse(f"a > b on util/U@{h}"), runs, FACTS) for h in (1, 8)]
    both = judge_report({"claims": ["a > b on util/U@1", "a > b on util/U@8"]}, runs, FACTS)
    raw = [v.weakest.p for v in single] + [v.p_reverse for v in single]  # holds and does-not-hold: one family
    assert [v.p_holm for v in both] + [v.p_reverse_holm for v in both] == pytest.approx(holm(raw))
    assert all(v.decisions == 4 for v in both) and all(v.decisions == 2 for v in single)
    assert "detectable g ≥" in both[0].statistic() and "in 4 decisions" in both[0].statistic()


def _verdict(text: str, p: float, p_reverse: float, pairs: int = 1) -> Verdict:
    claim = parse(text)
    return Verdict(claim, "inconclusive", "", [Pair(a, b, 1.0, 1.0, 2.0, p, p_reverse, (3, 3), 0.9)
                                               for a, b in claim.pairs[:pairs]])


def test_reversals_go_through_holm_too():
    """U@8 reversed at p 0.004 and U@15 at 0.012: alone each does not hold; in one file of two claims (four
    decisions) Holm keeps U@8 (0.016) and makes U@15 inconclusive (0.036 > 0.0125 ... adjusted 0.036 < 0.05, so
    it takes a third claim to lose it)."""
    alone = decide([_verdict("at > adaln on util/U@15", 0.988, 0.012)])[0]
    assert alone.verdict == CLAIM_FAILS and alone.p_reverse_holm == pytest.approx(0.024)
    file = decide([_verdict("at > adaln on util/U@8", 0.996, 0.004), _verdict("at > adaln on util/U@15", 0.988, 0.012),
                   _verdict("at > add on util/U@15", 0.6, 0.4)])
    assert [v.verdict for v in file] == [CLAIM_FAILS, CLAIM_INCONCLUSIVE, CLAIM_INCONCLUSIVE]
    assert file[0].p_reverse_holm == pytest.approx(0.024) and file[1].p_reverse_holm == pytest.approx(0.06)
    held = decide([_verdict("a > b on util/U@8", 0.001, 0.999), _verdict("a > c on util/U@8", 0.02, 0.98)])
    assert [v.verdict for v in held] == [CLAIM_HOLDS, CLAIM_INCONCLUSIVE]  # 0.02 x 3 decisions left > 0.05
    assert "needs ≈" in held[1].statistic() and "P(improvement) = 0.90" in held[1].statistic()


def test_the_guard_asks_the_right_row():
    """AdaLN-like: learned at U@1, at chance at U@8. 'at > adaln on U@8' is tested (a measured outcome); 'adaln > at
    on U@8' is not (the row claimed better is at chance there); a row not learned at U@1 makes either not tested."""
    runs = _runs({"at": {"util/U_1": [40.0, 42.0, 41.0], "util/U_8": [30.0, 32.0, 31.0]},
                  "adaln": {"util/U_1": [59.0, 58.0, 60.0], "util/U_8": [0.5, -1.0, 1.0]}})
    tested = judge(parse("at > adaln on util/U@8"), runs, FACTS)
    assert tested.verdict == CLAIM_HOLDS, tested.reason
    v = judge(parse("adaln > at on util/U@8"), runs, FACTS)
    assert v.verdict == NOT_TESTED and v.reason.startswith("adaln, claimed better, at chance on util/U@8")
    runs.loc[runs["config"] == "adaln", "util/U_1"] = [59.0, 3.0, 60.0]  # one seed never steers
    v = judge(parse("at > adaln on util/U@8"), runs, FACTS)
    assert v.verdict == NOT_TESTED and v.reason.startswith("adaln has not learned on util/U@1")
    # the Push-T probe: learned in-domain, at chance on Push-T; claimed worse there is a measured outcome
    probe = _runs({"aq": {"probe/r2": [0.8] * 3, "probe/r2_random_idm": [0.3] * 3, "probe/pusht/r2": [0.6, 0.62, 0.58],
                          "probe/pusht/r2_random_idm": [0.3] * 3, "probe/pusht/mse": [0.010, 0.011, 0.009]},
                   "deepconv": {"probe/r2": [0.7] * 3, "probe/r2_random_idm": [0.3] * 3,
                                "probe/pusht/r2": [0.3, 0.31, 0.29], "probe/pusht/r2_random_idm": [0.3] * 3,
                                "probe/pusht/mse": [0.020, 0.021, 0.019]}})
    assert judge(parse("aq < deepconv on probe/pusht/mse"), probe, FACTS).verdict == CLAIM_HOLDS
    assert judge(parse("deepconv < aq on probe/pusht/mse"), probe, FACTS).verdict == NOT_TESTED


def test_chance_is_max_of_the_reference_and_zero_with_its_noise_and_the_margin():
    # a negative reference does not lower the bar: 0.062 against -0.042 has not learned (gap 0.1 at least)
    runs = _runs({"a": {"probe/r2": [0.062] * 3, "probe/r2_random_idm": [-0.042] * 3, "probe/mse": [0.1, 0.2, 0.3]},
                  "b": {"probe/r2": [0.9] * 3, "probe/r2_random_idm": [0.0] * 3, "probe/mse": [0.0, 0.1, 0.05]}})
    v = judge(parse("b < a on probe/mse"), runs, FACTS)
    assert v.verdict == NOT_TESTED and "a has not learned" in v.reason
    # a noisy reference raises it: 0.5 clears 0.35 + 0.1, but not 0.35 + 2 x its seed std 0.1 + 0.1
    runs.loc[runs["config"] == "a", ["probe/r2", "probe/r2_random_idm"]] = [[0.5, 0.35]] * 3
    assert judge(parse("b < a on probe/mse"), runs, FACTS).verdict != NOT_TESTED
    runs.loc[runs["config"] == "a", "probe/r2_random_idm"] = [0.25, 0.35, 0.45]
    assert judge(parse("b < a on probe/mse"), runs, FACTS).verdict == NOT_TESTED


def test_effect_sizes_seeds_needed_and_probability_of_improvement():
    x, y = np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 2.0])
    assert hedges_g(x, y) == pytest.approx(1.0 * (1 - 3 / 15))  # d = 1, J = 0.8 for 3 + 3 seeds
    assert probability_of_improvement(x, y) == pytest.approx(7 / 9)  # 6 wins and 2 ties of 9
    n = seeds_needed(0.8, 0.05 / 4)
    assert pair_power(0.8, n, n, 0.05 / 4) >= 0.8 > pair_power(0.8, n - 1, n - 1, 0.05 / 4)
    assert seeds_needed(-0.3, 0.05) is None and seeds_needed(0.0, 0.05) is None


def test_detectable_d_has_the_power_it_claims():
    d = detectable_d(3, 3)
    assert 2.3 < d < 2.6 and detectable_d(10, 10) < 1.2
    rng = np.random.default_rng(0)
    x, y = rng.normal(d, 1, size=(20000, 3)), rng.normal(0, 1, size=(20000, 3))
    power = (stats.ttest_ind(x, y, axis=1, alternative="greater").pvalue < 0.05).mean()
    assert power == pytest.approx(0.8, abs=0.02)


def _draws(rng, draws: int, presets: int, rho: float, noise: float, seeds: int = 3):
    """(draws, presets x seeds) rec loss and a lower-is-better action metric: per-preset values with between-preset
    rank correlation rho and unit spread, plus seed noise of `noise` times that spread."""
    r = 2 * np.sin(np.pi * rho / 6)  # the Pearson correlation of a bivariate normal with Spearman's rho = rho
    latent = rng.multivariate_normal([0, 0], [[1, r], [r, 1]], size=(draws, presets))
    values = latent[:, :, None, :] + noise * rng.normal(size=(draws, presets, seeds, 2))
    return values[..., 0].reshape(draws, -1), values[..., 1].reshape(draws, -1)


def _reliability(values: np.ndarray, presets: int) -> np.ndarray:
    """zoo.analysis.mismatch.reliability on every draw at once (checked against it below)."""
    v = values.reshape(len(values), presets, -1)
    between, noise = v.mean(2).var(1, ddof=1), (v.var(2, ddof=1) / v.shape[2]).mean(1)
    return np.clip(1 - noise / between, 0, 1)


def _holds_rate(presets: int, rho: float, noise: float, draws: int = 300) -> float:
    """How often the mismatch rule says "holds": the rule's own decision on each draw's preset means."""
    rng = np.random.default_rng(int(1000 * rho + 10 * noise + presets))
    rec, act = _draws(rng, draws, presets, rho, noise)
    groups = pd.Series(np.repeat(np.arange(presets), 3))
    shrink = np.sqrt(_reliability(rec, presets) * _reliability(act, presets))
    assert shrink[0] == pytest.approx(np.sqrt(reliability(pd.Series(rec[0]), groups)
                                              * reliability(pd.Series(act[0]), groups)))
    means_rec, means_act = rec.reshape(draws, presets, 3).mean(2), act.reshape(draws, presets, 3).mean(2)
    rhos = stats.spearmanr(means_rec, means_act, axis=1).statistic
    rhos = np.diag(rhos[:draws, draws:]) if np.ndim(rhos) == 2 else np.atleast_1d(rhos)
    if presets < MIN_PRESETS:
        return 0.0  # the rule gives no verdict: descriptive
    decisions = [holm(list(decision_ps(r, presets, k))) for r, k in zip(rhos, shrink)]
    return float(np.mean([p_holds < 0.05 for p_holds, _ in decisions]))


@pytest.mark.parametrize("presets", [6, 8])
@pytest.mark.parametrize("noise", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("rho", [0.6, 0.9])
def test_mismatch_says_holds_rarely_when_reconstruction_does_predict_actions(presets, noise, rho):
    """Seed noise of 0.5 to 2 times the between-preset spread (DeepConv's probe/mse: about 2) must not make the
    claim hold by itself."""
    assert _holds_rate(presets, rho, noise) <= 0.05


def test_mismatch_can_say_holds_when_there_is_no_correlation():
    assert _holds_rate(presets=20, rho=0.0, noise=0.5) > 0.4


def _mismatch_runs(presets: int, sign: float) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    names = np.repeat([f"p{i}" for i in range(presets)], 3)
    rec = np.repeat(np.arange(float(presets)), 3) + 0.1 * rng.normal(size=3 * presets)
    mse = sign * rec + 0.1 * rng.normal(size=3 * presets) + 20
    return pd.DataFrame({"config": names, "val/rec_loss": rec, "probe/mse": mse})


@pytest.mark.parametrize("sign, expected", [(1.0, FAILS), (-1.0, HOLDS)])
def test_mismatch_verdicts_on_known_outcomes(sign, expected):
    row = mismatch(_mismatch_runs(10, sign), FACTS).set_index("metric").loc["probe/mse"]
    assert row.verdict == expected and row.presets == 10, row.reason


def test_mismatch_below_eight_presets_is_descriptive_and_drops_presets_at_chance():
    row = mismatch(_mismatch_runs(6, 1.0), FACTS).set_index("metric").loc["probe/mse"]
    assert row.verdict == DESCRIPTIVE and "a decision would need ≈" in row.reason
    assert presets_needed(0.2, 1.0) > presets_needed(-0.5, 1.0) and presets_needed(0.5, 1.0) is None
    runs = _mismatch_runs(10, 1.0)
    runs["probe/r2"], runs["probe/r2_random_idm"] = 0.8, 0.1
    runs.loc[runs["config"].isin(["p0", "p1", "p2"]), "probe/r2"] = 0.12  # three presets at chance on the probe
    row = mismatch(runs, FACTS).set_index("metric").loc["probe/mse"]
    assert row.presets == 7 and row.dropped == "p0, p1, p2" and row.verdict == DESCRIPTIVE
