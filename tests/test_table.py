"""`zoo table`: golden tables from a store filled with known numbers, target resolution, errors."""
import io

import pandas as pd
import pytest

from registry import ConfigError
from zoo.cli import main as zoo
from zoo.store.names import row_label
from zoo.sweep.stored import open_sweep

TRIALS = {
    "fdm=add seed=0": {"util/U_1": 10.0, "util/U_8": 1.0, "probe/mse": 0.3, "val/rec_loss": 2.0},
    "fdm=add seed=1": {"util/U_1": 14.0, "util/U_8": 3.0, "probe/mse": 0.5, "val/rec_loss": 2.0},
    "fdm=at seed=0": {"util/U_1": 20.0, "util/U_8": 5.0, "probe/mse": 0.5, "val/rec_loss": 2.0},
    "fdm=at seed=1": {"util/U_1": 22.0, "util/U_8": 7.0, "probe/mse": 0.7, "val/rec_loss": 2.0},
    "fdm=concat seed=0": {"util/U_1": 5.0, "probe/mse": 0.9, "val/rec_loss": 2.0},
}
REPORT = {"table": "utilization", "metrics": ["util/U@1", "util/U@8", "probe/mse"]}

GOLDEN_MD = """\
| fdm | util/U@1 ↑ | util/U@8 ↑ | probe/mse ↓ |
|---|---|---|---|
| add | 12.000 ± 2.828 | 2.000 ± 1.414 | **0.400 ± 0.141** |
| at | **21.000 ± 1.414** | **6.000 ± 1.414** | 0.600 ± 0.141 |
| concat | 5.000 | – | 0.900 |"""

GOLDEN_LATEX = r"""\begin{tabular}{lccc}
\toprule
fdm & util/U@1 $\uparrow$ & util/U@8 $\uparrow$ & probe/mse $\downarrow$ \\
\midrule
add & $12.000 \pm 2.828$ & $2.000 \pm 1.414$ & $\mathbf{0.400 \pm 0.141}$ \\
at & $\mathbf{21.000 \pm 1.414}$ & $\mathbf{6.000 \pm 1.414}$ & $0.600 \pm 0.141$ \\
concat & $5.000$ & – & $0.900$ \\
\bottomrule
\end{tabular}"""


def _table(capsys, *args):
    assert zoo(["table", *args]) == 0
    return capsys.readouterr().out


def test_golden_markdown_latex_csv(fake_sweep, capsys, tmp_path):
    uri, parent, _ = fake_sweep("golden", TRIALS, REPORT)
    out = _table(capsys, "golden", "--tracking-uri", uri)
    assert out == f"golden (utilization)\n\n{GOLDEN_MD}\n"
    assert GOLDEN_LATEX in _table(capsys, "golden", "--tracking-uri", uri, "--format", "latex")

    csv = pd.read_csv(io.StringIO(_table(capsys, "golden", "--tracking-uri", uri, "--format", "csv")),
                      index_col="fdm")
    assert list(csv.index) == ["add", "at", "concat"]
    assert csv.loc["add", "util/U@1:mean"] == pytest.approx(12.0)
    assert csv.loc["add", "util/U@1:std"] == pytest.approx(2 ** 1.5)
    assert csv.loc["at", "util/U@8:n"] == 2 and csv.loc["concat", "util/U@1:n"] == 1
    assert pd.isna(csv.loc["concat", "util/U@8:mean"])
    assert csv.loc["add", "best"] == "probe/mse" and csv.loc["at", "best"] == "util/U@1 util/U@8"

    # --out infers the format from its suffix; every table is logged to the parent run.
    out_file = tmp_path / "t.tex"
    _table(capsys, "golden", "--tracking-uri", uri, "--out", str(out_file))
    assert out_file.read_text().strip() == GOLDEN_LATEX
    import mlflow

    logged = sorted(a.path for a in mlflow.MlflowClient(uri).list_artifacts(parent, "tables"))
    assert logged == ["tables/golden.csv", "tables/golden.md", "tables/golden.tex"]


def test_metrics_option_and_lower_is_better(fake_sweep, capsys):
    uri, _, _ = fake_sweep("pick", TRIALS, REPORT)
    out = _table(capsys, "pick", "--tracking-uri", uri, "--metrics", "probe/mse")
    assert "| fdm | probe/mse ↓ |" in out and "| add | **0.400 ± 0.141** |" in out and "U@1" not in out


def test_sweep_by_name_file_or_parent_id_newest_first(fake_sweep, tmp_path):
    uri, first, _ = fake_sweep("again", TRIALS, REPORT)
    _, newest, _ = fake_sweep("again", {"fdm=at seed=0": {"util/U_1": 1.0}}, REPORT)
    assert open_sweep("again", uri).parent_id == newest
    assert len(open_sweep(first, uri).runs) == len(TRIALS)
    spec_file = tmp_path / "whatever.yaml"
    spec_file.write_text("name: again\n")
    assert open_sweep(str(spec_file), uri).parent_id == newest


def test_unknown_sweep_lists_known_ones(fake_sweep, capsys):
    uri, _, ids = fake_sweep("stored_only", TRIALS, REPORT)
    with pytest.raises(ConfigError, match=r"unknown sweep 'stored_onyl': did you mean 'stored_only'\? available: "
                                          r".*fdm_conditioning.*stored_only"):
        open_sweep("stored_onyl", uri)
    with pytest.raises(ConfigError, match="has no runs in .*run `zoo sweep mismatch` first"):
        open_sweep("mismatch", uri)
    with pytest.raises(ConfigError, match="not a sweep's parent run"):
        open_sweep(ids["fdm=add seed=0"], uri)
    capsys.readouterr()
    assert zoo(["table", "nope", "--tracking-uri", uri]) == 2
    err = capsys.readouterr().err
    assert err.startswith("zoo: error: unknown sweep 'nope'") and err.count("\n") == 1


def test_missing_metrics_name_what_was_logged(fake_sweep):
    uri, _, _ = fake_sweep("few", TRIALS, {"metrics": ["planning/success"]})
    with pytest.raises(ConfigError, match=r"none of the metrics planning/success .*logged: probe/mse, util/U_1"):
        from zoo.render.table import sweep_table

        sweep_table(open_sweep("few", uri))


def test_ties_are_all_bold(fake_sweep, capsys):
    uri, _, _ = fake_sweep("ties", {"fdm=add seed=0": {"util/U_8": 4.0}, "fdm=at seed=0": {"util/U_8": 4.0},
                                    "fdm=concat seed=0": {"util/U_8": 1.0}}, {"metrics": ["util/U@8"]})
    out = _table(capsys, "ties", "--tracking-uri", uri)
    assert "| add | **4.000** |" in out and "| at | **4.000** |" in out and "| concat | 1.000 |" in out


def test_probe_columns_come_with_their_references(fake_sweep, capsys):
    probe = {"probe/mse": 0.1, "probe/r2": 0.9, "probe/r2_random_idm": 0.3, "probe/r2_delta_f": 0.8}
    uri, _, _ = fake_sweep("refs", {"fdm=add seed=0": probe, "fdm=at seed=0": {**probe, "probe/r2": 0.7}},
                           {"metrics": ["probe/mse"]})
    out = _table(capsys, "refs", "--tracking-uri", uri)
    assert ("| fdm | probe/mse ↓ | probe/r2 ↑ | probe/r2_random_idm (ref) | probe/r2_delta_f (ref) |" in out)
    assert "| add | **0.100** | **0.900** | 0.300 | 0.800 |" in out  # references are never bold


def test_planning_columns_come_with_random_action_and_simulator_references(fake_sweep, capsys):
    plan = {"planning/success_shapes-reach": 20.0, "planning/success_shapes-reach_random_actions": 10.0,
            "planning/sim_success_shapes-reach": 100.0, "planning/aggregate_norm": 20.0,
            "planning/aggregate_norm_random_actions": 10.0}
    uri, _, _ = fake_sweep("plan", {"preset=a seed=0": plan, "preset=b seed=0": {**plan, "planning/aggregate_norm": 5.0}},
                           {"metrics": ["planning/success_shapes-reach", "planning/aggregate_norm"]})
    out = _table(capsys, "plan", "--tracking-uri", uri)
    assert ("| preset | planning/success_shapes-reach ↑ | planning/success_shapes-reach_random_actions (ref) | "
            "planning/sim_success_shapes-reach (ref) | planning/aggregate_norm ↑ | "
            "planning/aggregate_norm_random_actions (ref) |") in out
    assert "| a | **20.000** | 10.000 | 100.000 | **20.000** | 10.000 |" in out


def test_row_labels_drop_the_seed_and_keep_spaced_values():
    assert row_label("fdm=at seed=1") == "fdm=at"
    assert row_label('eval.metrics=["util", "probe"] seed=0 loss.lambda_v=0.1') == \
        'eval.metrics=["util", "probe"] loss.lambda_v=0.1'
    assert row_label("preset=act_lam seed=2 fdm=at", keys=["preset"]) == "preset=act_lam"
    assert row_label("seed=0") == "(base)"


def test_a_multi_objective_search_marks_its_pareto_front(fake_sweep, capsys):
    trials = {f"lambda_g={g} seed={s}": {"val/rec_loss": rec + s / 100, "val/probe_r2": r2}
              for g, rec, r2 in ((0.1, 1.0, 0.5), (0.2, 2.0, 0.9), (0.3, 2.5, 0.4)) for s in (0, 1)}
    search = {"metric": ["val/rec_loss", "val/probe_r2"], "mode": ["min", "max"],
              "space": {"loss.lambda_g": {"type": "uniform", "low": 0.0, "high": 1.0}}}
    uri, _, _ = fake_sweep("pareto", trials, {"metrics": ["val/rec_loss"]}, search=search)
    out = _table(capsys, "pareto", "--tracking-uri", uri)
    # 0.3 loses to 0.1 on both; 0.1 (lower loss) and 0.2 (higher R²) trade off
    assert ("Pareto front on val/rec_loss (min), val/probe_r2 (max): lambda_g=0.1; lambda_g=0.2 (no other row is "
            "at least as good on every one).") in out
    assert "val/probe_r2 ↑" in out  # every objective is a column
    csv = pd.read_csv(io.StringIO(_table(capsys, "pareto", "--tracking-uri", uri, "--format", "csv")))
    assert list(csv["pareto"]) == [True, True, False]
