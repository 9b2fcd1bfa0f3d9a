"""The paper's claims: parsing, verdicts on synthetic seeds with known outcomes, the paper's column, `zoo results`."""
import dataclasses

import mlflow
import numpy as np
import pandas as pd
import pytest

from registry import ConfigError
from zoo.analysis.claims import FAILS, HOLDS, INCONCLUSIVE, NOT_TESTED, judge, parse
from zoo.cli import main as zoo
from zoo.metrics import FACTS
from zoo.store.tags import Tag


def _runs(rows: dict[str, list[float]], key: str = "util/U_15") -> pd.DataFrame:
    # every row learned at one step (the utilization family's primary metric), so the claim at h is what is tested
    learned = {"util/U_1": 50.0} if key.startswith("util/U_") else {}
    return pd.DataFrame([{"config": c, **learned, key: v} for c, values in rows.items() for v in values])


def test_parse_chains_groups_and_pairs():
    c = parse("act_lam < baseline < mformer on probe/mse")
    assert (c.op, c.metric, c.groups) == ("<", "probe/mse", (("act_lam",), ("baseline",), ("mformer",)))
    assert c.pairs == [("act_lam", "baseline"), ("baseline", "mformer")]
    assert parse("at > add, adaln on util/U@15").pairs == [("at", "add"), ("at", "adaln")]


@pytest.mark.parametrize("text, problem", [
    ("at > adaln", "names no metric"),
    ("at > adaln on", "names no metric"),
    ("at adaln on util/U@15", "has no > or <"),
    ("a > b < c on probe/mse", "mixes > and <"),
    ("at > on util/U@15", "empty row"),
    ("at > add, on util/U@15", "empty row"),
    ("at > at on util/U@15", "names a row twice"),
])
def test_malformed_claims_get_one_line_errors(text, problem):
    with pytest.raises(ConfigError, match=problem) as err:
        parse(text)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("rows, verdict", [
    ({"at": [40.0, 41.0, 42.0], "adaln": [30.0, 31.0, 29.5]}, HOLDS),
    ({"at": [20.0, 21.0, 19.0], "adaln": [30.0, 31.0, 29.5]}, FAILS),
    ({"at": [30.0, 35.0, 25.0], "adaln": [29.0, 34.0, 26.0]}, INCONCLUSIVE),
    ({"at": [40.0, 41.0], "adaln": [30.0, 31.0]}, INCONCLUSIVE),   # two seeds: too few to tell, however clear
])
def test_verdicts_on_known_outcomes(rows, verdict):
    v = judge(parse("at > adaln on util/U@15"), _runs(rows), FACTS)
    assert v.verdict == verdict
    if verdict != INCONCLUSIVE or len(rows["at"]) >= 3:
        pair = v.pairs[0]
        assert pair.diff == pytest.approx(np.mean(rows["at"]) - np.mean(rows["adaln"]))
        assert 0 <= pair.p <= 1 and pair.p + pair.p_reverse == pytest.approx(1)


def test_every_pair_must_hold_and_one_reversal_fails_it():
    rows = {"at": [40.0, 41.0, 42.0], "add": [30.0, 31.0, 29.0], "adaln": [39.0, 42.0, 41.5]}
    v = judge(parse("at > add, adaln on util/U@15"), _runs(rows), FACTS)
    assert v.verdict == INCONCLUSIVE and v.weakest.b == "adaln" and "weakest of 2 pairs" in v.statistic()
    rows["adaln"] = [50.0, 51.0, 52.0]
    assert judge(parse("at > add, adaln on util/U@15"), _runs(rows), FACTS).verdict == FAILS


def test_lower_is_better_chain_and_deterministic_metrics():
    runs = _runs({"a": [1.0, 1.0, 1.0], "b": [2.0, 2.0, 2.0], "c": [3.0, 3.0, 3.0]}, "eff/gflops_per_frame")
    assert judge(parse("a < b < c on eff/gflops_per_frame"), runs, FACTS).verdict == HOLDS
    assert judge(parse("c < a on eff/gflops_per_frame"), runs, FACTS).verdict == FAILS
    assert judge(parse("a < a2 on eff/gflops_per_frame"), runs, FACTS).verdict == NOT_TESTED  # a row with no trial


def test_claim_on_a_metric_no_trial_logged_is_inconclusive():
    v = judge(parse("at > adaln on util/U@99"), _runs({"at": [1.0] * 3, "adaln": [0.0] * 3}), FACTS)
    assert v.verdict == INCONCLUSIVE and v.reason == "no trial logged util/U@99" and not v.pairs


TRIALS = {f"fdm={f} seed={s}": {"util/U_1": 50.0 + s, "util/U_15": base + s, "val/rec_loss": 1.0 + s / 10}
          for f, base in (("at", 40.0), ("adaln", 30.0), ("add", 41.0)) for s in range(3)}
REPORT = {"table": "utilization", "metrics": ["util/U@15"],
          "paper": {"source": "Tab. B.10", "values": {"at": {"util/U@15": 46.3}, "adaln": {"util/U@15": 30.0}}},
          "claims": ["at > adaln on util/U@15", "at > add on util/U@15"]}


def test_table_and_report_show_the_paper_column_and_verdicts(fake_sweep, capsys, tmp_path):
    uri, _, _ = fake_sweep("claimed", TRIALS, REPORT)
    assert zoo(["table", "claimed", "--tracking-uri", uri]) == 0
    out = capsys.readouterr().out
    assert "| fdm | util/U@15 ↑ | util/U@15 (paper) |" in out
    assert "| at | 41.000 ± 1.000 | 46.3 |" in out and "| add | **42.000 ± 1.000** | – |" in out
    assert "| at > adaln on util/U@15 | **holds** | Δ = +10, g = 8.00" in out
    assert "| at > add on util/U@15 | **inconclusive** |" in out
    page = tmp_path / "claimed.html"
    assert zoo(["report", "claimed", "--tracking-uri", uri, "--out", str(page)]) == 0
    assert "<th>util/U@15 (paper)</th>" in page.read_text() and "<b>holds</b>" in page.read_text()
    assert "claim at > adaln on util/U@15: holds (Δ = +10" in capsys.readouterr().out


def test_zoo_results_writes_every_sweep_and_logs_a_copy(fake_sweep, tmp_path, capsys):
    uri, parent, _ = fake_sweep("fdm_conditioning", TRIALS, REPORT)
    out = tmp_path / "RESULTS.md"
    assert zoo(["results", "fdm_conditioning", "mismatch", "--tracking-uri", uri, "--out", str(out)]) == 0
    text = out.read_text()
    assert "| [fdm_conditioning](#fdm_conditioning) | 2 | 1 | 0 | 1 | 0 |" in text
    assert "| mismatch | not in the record or the store yet: `zoo sweep mismatch` |" in text
    assert f"Run: parent `{parent}`, finished, 9 of 9 trials finished" in text
    assert "Paper column: Tab. B.10." in text and "| at > adaln on util/U@15 | **holds** |" in text
    assert "one-sided Welch t-test" in text and "clears chance by at least 10%" in text
    assert "1 of 2 sweeps measured, 1 claims hold, 0 do not, 1 inconclusive, 0 not tested" in capsys.readouterr().out
    client = mlflow.MlflowClient(uri)
    logged = client.search_runs([e.experiment_id for e in client.search_experiments()], "tags.`zoo.role` = 'results'")
    assert logged and client.download_artifacts(logged[0].info.run_id, "RESULTS.md", str(tmp_path / "dl"))
    assert zoo(["results", "nope", "--tracking-uri", uri, "--out", str(out)]) == 2


def test_zoo_results_gives_a_resumed_sweep_the_time_it_ran_not_its_pauses(fake_sweep, tmp_path):
    uri, parent, _ = fake_sweep("fdm_conditioning", TRIALS, REPORT)
    client = mlflow.MlflowClient(uri)
    for step, minutes in enumerate([30.0, 12.5]):  # what `zoo sweep` and `--resume` log
        client.log_metric(parent, "sweep/session_min", minutes, step=step)
    out = tmp_path / "RESULTS.md"
    assert zoo(["results", "fdm_conditioning", "--tracking-uri", uri, "--out", str(out)]) == 0
    assert "wall time 42.5 min in 2 sessions" in out.read_text()


@pytest.mark.parametrize("claim, problem", [
    ("fdm_at > adaln on util/U@1", "unknown row 'fdm_at'"),
    ("at > adaln on planning/success", "no trial logs 'planning/success'"),
    ("at adaln on util/U@1", "has no > or <"),
])
def test_dry_run_rejects_bad_claims_and_paper_rows(claim, problem, capsys):
    assert zoo(["sweep", "fdm_conditioning", "--dry-run", "base.scale=tiny", f"report.claims=[{claim}]"]) == 2
    err = capsys.readouterr().err
    assert problem in err and err.count("\n") == 1
    assert zoo(["sweep", "fdm_conditioning", "--dry-run", "base.scale=tiny",
                "report.paper.values={atfdm: {util/U@1: 1.0}}"]) == 2
    assert "sweep.report.paper.values: unknown row 'atfdm'" in capsys.readouterr().err


@pytest.mark.parametrize("command, changed", [
    ("zoo sweep fdm_conditioning 'grid.fdm=[add,at]'", False),  # a cut grid: the file as it ran
    ("zoo sweep fdm_conditioning", True),  # the hash logged is not the file's as it is now
])
def test_results_names_a_changed_sweep_file_but_not_a_cut_grid(log_sweep, tmp_path, command, changed):
    from zoo.sweep.spec import load, spec_hash

    uri, parent, _ = log_sweep(f"sqlite:///{tmp_path / 'mlflow.db'}", "fdm_conditioning", TRIALS, REPORT)
    client = mlflow.MlflowClient(uri)
    client.set_tag(parent, "zoo.spec_hash", spec_hash(load("fdm_conditioning", ["grid.fdm=[add,at]"])))
    client.set_tag(parent, "zoo.command", command)
    out = tmp_path / "RESULTS.md"
    assert zoo(["results", "fdm_conditioning", "--tracking-uri", uri, "--out", str(out)]) == 0
    assert ("The sweep file changed after this run" in out.read_text()) is changed


def test_results_shows_a_part_of_a_sweep_run_under_another_name(log_sweep, tmp_path):
    """`zoo sweep FILE name=other "grid.fdm=[...]"` measures some rows on their own: RESULTS.md shows them in FILE's
    section, whether or not the whole file has run, and the summary row points there."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    out = tmp_path / "RESULTS.md"
    _, part, _ = log_sweep(uri, "fdm_long", {k: v for k, v in TRIALS.items() if k.startswith("fdm=at")}, REPORT)
    client = mlflow.MlflowClient(uri)
    client.set_tag(part, "zoo.command", "zoo sweep fdm_conditioning name=fdm_long 'grid.fdm=[at]'")
    assert zoo(["results", "fdm_conditioning", "mismatch", "--tracking-uri", uri, "--out", str(out)]) == 0
    text = out.read_text()
    assert "not in the record or the store yet: `zoo sweep fdm_conditioning`; [parts of it](#fdm_conditioning) were" in text
    assert "### fdm_conditioning, run as `fdm_long`" in text and f"Run: parent `{part}`" in text
    assert "| mismatch | not in the record or the store yet: `zoo sweep mismatch` |" in text  # no part of it ran
    _, whole, _ = log_sweep(uri, "fdm_conditioning", TRIALS, REPORT)
    assert zoo(["results", "fdm_conditioning", "--tracking-uri", uri, "--out", str(out)]) == 0
    text = out.read_text()
    assert f"Run: parent `{whole}`" in text and "Parts of this sweep run under other names:" in text
    assert text.index(f"Run: parent `{whole}`") < text.index("### fdm_conditioning, run as `fdm_long`")


PARTS_FILE = """name: parts_demo
description: two rows, run in parts
base: {scale: tiny}
grid: {fdm: [at, adaln], seed: [0, 1, 2]}
report: {claims: ["at > adaln on util/U@15"]}
"""


def test_results_assembles_a_table_from_its_parts_and_judges_it_only_when_it_is_one_recipe(
        log_sweep, tmp_path, monkeypatch):
    """Rows run as separate sweeps of one file: their union is the file's table, judged when every part ran the
    file's base and the same code and each row's trials differ in their seed only; a part on another base is not
    a part of it."""
    from zoo.sweep.spec import load

    monkeypatch.chdir(tmp_path)
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "parts_demo.yaml").write_text(PARTS_FILE)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = mlflow.MlflowClient(uri)
    parts = {}
    for name, overrides in [("demo_at", ["grid.fdm=[at]"]), ("demo_adaln", ["grid.fdm=[adaln]"]),
                            ("demo_short", ["grid.fdm=[adaln]", "base.overrides=[train.steps=5]"])]:
        spec = dataclasses.asdict(load("parts_demo", [f"name={name}", *overrides]))
        fdm = spec["grid"]["fdm"][0]
        trials = {f"fdm={fdm} seed={s}": {"util/U_1": 50.0, "util/U_15": (40.0 if fdm == "at" else 30.0) + s}
                  for s in range(3)}
        _, parent, ids = log_sweep(uri, name, trials, spec=spec)
        client.set_tag(parent, "zoo.command", f"zoo sweep parts_demo name={name} " + " ".join(overrides))
        client.set_tag(parent, "mlflow.source.git.commit", "a" * 40)
        for run_id in ids.values():
            client.log_param(run_id, "train.lr", "0.0003")
        parts[name] = (parent, ids)
    out = tmp_path / "RESULTS.md"

    def results() -> str:
        assert zoo(["results", "parts_demo", "--tracking-uri", uri, "--out", str(out)]) == 0
        return out.read_text()

    text = results()
    assert "Assembled from 2 parts" in text and "- `demo_adaln`, 3 trials taken" in text
    assert "| at > adaln on util/U@15 | **holds** |" in text and "| [parts_demo](#parts_demo) | 1 | 1 | 0 | 0 | 0 |" in text
    assert "### parts_demo, run as `demo_short`" in text  # shown as a part, not taken into the table
    # a row's seeds started from two pretrain runs (parts in two stores each train it): one recipe while their
    # config keys agree. The second came in through the record, which logs it under a new id: the trial's param
    # names the id it was exported as.
    experiment = client.get_run(parts["demo_adaln"][0]).info.experiment_id
    exported = "0a" * 16
    pretrains = [client.create_run(experiment, tags={Tag.ROLE: "pretrain", Tag.PRETRAIN_KEY: "k-450steps", **tags})
                 .info.run_id for tags in ({}, {Tag.SOURCE_RUN: exported})]
    for seed in range(3):
        client.log_param(parts["demo_adaln"][1][f"fdm=adaln seed={seed}"], "train.init_from",
                         f"runs:/{exported if seed == 2 else pretrains[0]}")
    assert "| at > adaln on util/U@15 | **holds** |" in results()
    client.set_tag(pretrains[1], Tag.PRETRAIN_KEY, "other-450steps")
    assert "row fdm=adaln's trials resolved to different configs (train.init_from)" in results()
    client.set_tag(pretrains[1], Tag.PRETRAIN_KEY, "k-450steps")
    client.log_param(parts["demo_adaln"][1]["fdm=adaln seed=1"], "data.episodes", "7")
    client.set_tag(parts["demo_adaln"][0], "mlflow.source.git.commit", "0" * 40)
    text = results()
    assert "**Claims not judged** (1 not tested)" in text and "git cannot compare them here" in text
    assert "row fdm=adaln's trials resolved to different configs (data.episodes)" in text
    assert "| [parts_demo](#parts_demo) | 1 | 0 | 0 | 0 | 1 |" in text


def test_a_later_part_does_not_replace_a_finished_point_unless_asked(log_sweep, tmp_path, monkeypatch):
    """The same points finished twice: the first part keeps them and the rerun is listed as not taken; with
    --replace-finished the newest is taken and the older trials are listed as replaced."""
    import time

    from zoo.sweep.spec import load

    monkeypatch.chdir(tmp_path)
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "parts_demo.yaml").write_text(PARTS_FILE)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = mlflow.MlflowClient(uri)
    for name, fdm, base in [("demo_at", "at", 40.0), ("demo_adaln", "adaln", 30.0), ("demo_at_again", "at", 20.0)]:
        overrides = [f"grid.fdm=[{fdm}]"]
        spec = dataclasses.asdict(load("parts_demo", [f"name={name}", *overrides]))
        trials = {f"fdm={fdm} seed={s}": {"util/U_1": 50.0, "util/U_15": base + s} for s in range(3)}
        _, parent, _ = log_sweep(uri, name, trials, spec=spec)
        client.set_tag(parent, "zoo.command", f"zoo sweep parts_demo name={name} " + " ".join(overrides))
        client.set_tag(parent, "mlflow.source.git.commit", "a" * 40)
        time.sleep(0.05)  # parts are ordered by their start
    out = tmp_path / "RESULTS.md"
    assert zoo(["results", "parts_demo", "--tracking-uri", uri, "--out", str(out)]) == 0
    text = out.read_text()
    assert "- `demo_at`, 3 trials taken" in text and "| at > adaln on util/U@15 | **holds** |" in text
    assert text.count("of `demo_at_again` (run `") == 3 and "not taken: `demo_at` finished that point first" in text
    assert zoo(["results", "parts_demo", "--tracking-uri", uri, "--out", str(out), "--replace-finished"]) == 0
    text = out.read_text()
    assert "- `demo_at_again`, 3 trials taken" in text and text.count("replaced by the newer `demo_at_again`") == 3
    assert "| at > adaln on util/U@15 | **does not hold** |" in text  # 21 against 31: the rerun reverses it
