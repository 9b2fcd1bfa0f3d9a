"""Every sweep shipped in zoo/sweeps: --dry-run builds its Tune objects, and it runs end to end at the tiny scale.

A new sweep file is covered here without new test code."""
import re

import mlflow
import pytest
import yaml

from zoo import SHIPPED_SWEEPS
from zoo.cli import main
from zoo.config import load_config
from zoo.sweep.run import run
from zoo.sweep.spec import load, trials

SWEEPS = sorted(SHIPPED_SWEEPS.glob("*.yaml"))
FEW_STEPS = ["train.steps=4", "train.val_every=2", "train.ckpt_every=2"]
TRIALS = 2  # a cut sweep's trials, run one at a time: one worker process runs both (Tune reuses it), where two
# side by side would each import torch, zoo and Ray (~7 s of CPU) for 4 steps of training


def test_the_shipped_sweeps_are_found():
    assert len(SWEEPS) >= 6, f"the shipped sweeps are missing from {SHIPPED_SWEEPS}"


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_dry_run_builds_every_shipped_sweep(path, capsys):
    assert main(["sweep", path.stem, "--dry-run"]) == 0
    assert "tune: " in capsys.readouterr().out


def _cut(body: dict) -> dict:
    """The same sweep with <= TRIALS trials of a few steps: the first values of each grid axis, 2 Optuna samples.
    The dry run above checks the full grid."""
    budget = TRIALS
    for key, values in body.get("grid", {}).items():
        keep = max(1, min(len(values), budget))
        body["grid"][key] = values[:keep]
        budget //= keep
    if "search" in body:
        body["search"]["num_samples"] = 2
        if body["search"].get("scheduler"):
            body["search"]["scheduler"]["grace_period"] = 2
    body.setdefault("base", {})["overrides"] = list(body["base"].get("overrides", [])) + FEW_STEPS
    if body.get("pretrain"):
        body["pretrain"]["overrides"] = list(body["pretrain"].get("overrides", [])) + FEW_STEPS
    # the paper's rows and claims name rows the cut grid no longer has (the dry run above checks them in full)
    body.get("report", {}).pop("paper", None)
    body.get("report", {}).pop("claims", None)
    return body


@pytest.mark.slow
@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_shipped_sweep_runs_end_to_end(path, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))  # its own caches: a cached pretrain stage would log no run here
    small = tmp_path / path.name
    small.write_text(yaml.safe_dump(_cut(yaml.safe_load(path.read_text()))))
    spec = load(str(small), ["base.scale=tiny"])
    expected = spec.search.num_samples if spec.search else len(trials(spec))
    assert expected <= TRIALS
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    assert run(str(small), ["base.scale=tiny"], tracking_uri=uri, max_concurrent=1) == 0

    client = mlflow.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=100)
    parents = [r for r in runs if r.data.tags.get("zoo.role") == "parent"]
    children = [r for r in runs if r.data.tags.get("zoo.role") == "trial"]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert len(children) == expected and all(r.info.status == "FINISHED" for r in children)
    assert len([r for r in runs if r.data.tags.get("zoo.role") == "pretrain"]) == (1 if spec.pretrain else 0)
    steps = load_config(["scale=tiny"]).dims.frames - 1
    for metric in spec.report.metrics:  # every column is logged, but horizons beyond the tiny windows' T-1
        horizon = re.search(r"[@_](\d+)$", metric)
        if horizon and int(horizon.group(1)) > steps:
            continue
        # logged (NaN is allowed: planning/aggregate_norm is undefined when the tiny Simulator never succeeds),
        # except by trials the scheduler stopped before their final metrics, which say so
        finished = [r for r in children if "zoo.stopped_early" not in r.data.tags]
        assert not finished or any(metric.replace("@", "_") in r.data.metrics for r in finished), metric
    out = capsys.readouterr().out
    assert f"[sweep] {spec.name}: parent run {parents[0].info.run_id}" in out
    assert [a.path for a in client.list_artifacts(parents[0].info.run_id, "tables")] == [f"tables/{spec.name}.md"]
