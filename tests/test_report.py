"""`zoo report`: every section, valid PNG figures, mismatch correlations equal to scipy's on the same numbers."""
import base64
import io
import re

import numpy as np
import pytest
from PIL import Image
from scipy import stats

from zoo.analysis.mismatch import conclusion
from zoo.analysis.mismatch import mismatch as analysed
from zoo.cli import main as zoo
from zoo.metrics import FACTS
from zoo.metrics.attention import attention_heatmap
from zoo.metrics.spectrum import spectrum_figure
from zoo.sweep.stored import open_sweep


def mismatch(runs, named=()):
    """The mismatch table with the metric registry's facts, as zoo report computes it."""
    return analysed(runs, FACTS, named)

REC = [1.0, 1.2, 1.5, 1.9, 2.4, 3.0]
PROBE = [0.10, 0.12, 0.11, 0.20, 0.22, 0.30]        # rises with rec_loss: aligned (lower rec, better probe)
UTIL8 = [10.0, 20.0, 40.0, 30.0, 60.0, 80.0]      # higher-is-better, rises with rec_loss: inverted
ROLLOUT4 = [0.5, 0.1, 0.4, 0.2, 0.45, 0.15]         # unrelated: weak
NAMES = [f"fdm={f} seed={s}" for f in ("add", "concat", "at") for s in (0, 1)]


@pytest.fixture
def sweep_store(fake_sweep):
    trials = {n: {"val/rec_loss": r, "probe/mse": p, "util/U_1": u / 2, "util/U_8": u, "rollout/mse_4": o,
                  "rollout/mse_1": r}
              for n, r, p, u, o in zip(NAMES, REC, PROBE, UTIL8, ROLLOUT4)}
    curves = {n: {"val/rec_loss": [(10, 3 * r), (20, 2 * r), (30, r)], "val/grid_loss": [(10, 0.3), (30, 0.2)],
                  "val/action_loss": [(10, 0.01), (30, 0.02)]} for n, r in zip(NAMES, REC)}
    rng = np.random.default_rng(0)
    figures = {n: {"spectrum.png": spectrum_figure({"lam": rng.normal(size=(40, 8))}),
                   "attention.png": attention_heatmap(rng.dirichlet(np.ones(16), size=(3, 2)), grid=4)}
               for n in NAMES[::2]}
    return fake_sweep("mismatch_demo", trials, {"table": "mismatch", "metrics": ["val/rec_loss", "probe/mse"]},
                      curves, figures)


def test_correlations_match_scipy(sweep_store):
    uri, _, _ = sweep_store
    runs = open_sweep("mismatch_demo", uri).runs
    table = mismatch(runs).set_index("metric")
    # one metric per action family (the longest utilization horizon unless the table names one), rollouts apart; a
    # one-step rollout is the reconstruction itself
    assert sorted(table.index) == ["probe/mse", "rollout/mse_4", "util/U_8"]
    assert list(mismatch(runs, ["val/rec_loss", "util/U@1"])["metric"]) == ["probe/mse", "util/U_1", "rollout/mse_4"]
    def means(values):  # per preset (fdm), in trial order: the unit of the mismatch is the model
        return np.asarray(values).reshape(3, 2).mean(1)

    for metric, values in {"probe/mse": PROBE, "util/U_8": UTIL8, "rollout/mse_4": ROLLOUT4}.items():
        row = table.loc[metric]
        sign = -1 if metric.startswith("util") else 1
        assert row.alignment == pytest.approx(sign * stats.spearmanr(means(REC), means(values))[0])
        assert row.n == len(REC) and row.presets == 3 and row.low <= row.high
    assert table.loc["rollout/mse_4", "verdict"] == "not counted" and not table.loc["rollout/mse_4", "counted"]
    for metric in ("probe/mse", "util/U_8"):  # 3 presets: however strong, too few independent models to tell
        assert table.loc[metric, "verdict"] == "descriptive" and "a verdict needs 8" in table.loc[metric, "reason"]
    assert conclusion(table.reset_index()).startswith("No verdict: fewer than 8 presets")


def test_report_has_every_section_and_valid_pngs(sweep_store, tmp_path, capsys):
    uri, parent, _ = sweep_store
    out = tmp_path / "report.html"
    assert zoo(["report", "mismatch_demo", "--tracking-uri", uri, "--out", str(out)]) == 0
    page = out.read_text()
    for anchor in ("table", "mismatch", "curves", "utilization", "spectra", "attention"):
        section = re.search(f'<section id="{anchor}">(.*?)</section>', page, re.DOTALL)
        assert section, anchor
        assert 'class="missing"' not in section.group(1), anchor
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == 3 + 3 + 3  # scatter, curves, utilization; a spectrum and an attention map per config
    for encoded in images:
        png = base64.b64decode(encoded)
        assert png.startswith(b"\x89PNG\r\n\x1a\n")
        with Image.open(io.BytesIO(png)) as img:
            img.verify()
    assert "<b>1.100 ± 0.141</b>" in page  # the table: add's val/rec_loss is the best (lowest) mean
    assert "No verdict: fewer than 8 presets" in page
    assert "No verdict: fewer than 8 presets" in capsys.readouterr().out
    import mlflow

    logged = [a.path for a in mlflow.MlflowClient(uri).list_artifacts(parent, "report")]
    assert logged == ["report/mismatch_demo.html"]


def test_sections_say_what_is_missing(fake_sweep, tmp_path):
    uri, _, _ = fake_sweep("bare", {"fdm=add seed=0": {"probe/mse": 0.1}, "fdm=at seed=0": {"probe/mse": 0.2}})
    out = tmp_path / "bare.html"
    assert zoo(["report", "bare", "--tracking-uri", uri, "--out", str(out)]) == 0
    page = out.read_text()
    assert page.count('class="missing"') == 6 and "Add spectrum to eval.metrics" in page
    assert "This sweep states no claims" in page
    assert "Not enough data to test the paper's claim" not in page  # no pairs at all: the missing note says why


def test_shared_pretrain_figures_stand_in_for_the_trials(fake_sweep, tmp_path):
    import mlflow

    from zoo.store.runs import log_png

    uri, parent, _ = fake_sweep("frozen_idm", {"fdm=add seed=0": {"util/U_1": 1.0}, "fdm=at seed=0": {"util/U_1": 2.0}})
    client = mlflow.MlflowClient(uri)
    pretrain = client.create_run(client.get_run(parent).info.experiment_id, run_name="pretrain",
                                 tags={"mlflow.parentRunId": parent, "zoo.role": "pretrain"}).info.run_id
    log_png(client, pretrain, "spectrum.png", spectrum_figure({"lam": np.random.default_rng(0).normal(size=(30, 6))}))
    out = tmp_path / "frozen.html"
    assert zoo(["report", "frozen_idm", "--tracking-uri", uri, "--out", str(out)]) == 0
    spectra = re.search('<section id="spectra">(.*?)</section>', out.read_text(), re.DOTALL).group(1)
    assert "pretrain stage (shared by every trial)" in spectra and 'class="missing"' not in spectra


def test_probes_at_chance_on_every_trial_are_not_counted_as_a_weak_correlation(fake_sweep):
    # the probe beats its random IDM on no trial: its ranks are noise, whatever they correlate with
    trials = {n: {"val/rec_loss": r, "probe/mse": 0.24 + o / 100, "probe/r2": -o / 10, "probe/r2_random_idm": -o / 10,
                  "rollout/mse_4": o} for n, r, o in zip(NAMES, REC, ROLLOUT4)}
    uri, _, _ = fake_sweep("chance_demo", trials, {"metrics": ["val/rec_loss", "probe/mse"]})
    table = mismatch(open_sweep("chance_demo", uri).runs).set_index("metric")
    assert "probe/r2" not in table.index  # the same ranking as probe/mse: counted once
    assert table.loc["probe/mse", "verdict"] == "not counted" and table.loc["probe/mse", "at_chance"]
    assert table.loc["probe/mse", "reason"].startswith("at chance")
    text = conclusion(table.reset_index())
    assert text.startswith("Not tested: no action metric is off chance") and "every preset: probe/mse" in text
    # the same probes off chance on every seed are counted again
    for name, p in zip(NAMES, PROBE):
        trials[name]["probe/r2"], trials[name]["probe/mse"] = 0.5, p  # preset means that differ, to be ranked
    uri, _, _ = fake_sweep("learned_demo", trials, {"metrics": ["val/rec_loss", "probe/mse"]})
    table = mismatch(open_sweep("learned_demo", uri).runs).set_index("metric")
    assert not table["at_chance"].any() and table.loc["probe/mse", "counted"]
