"""`zoo sweep`: Ray Tune trials, MLflow parent/child runs, Optuna, failures, bad files, killed-driver resume."""
import math
import os
import signal
import subprocess
import sys
import time

import mlflow
import pytest
import yaml

from registry import ConfigError
from zoo.store.keys import metric_key
from zoo.store.tags import Tag
from zoo.sweep import estimate
from zoo.sweep.run import run
from zoo.sweep.spec import load, trials


def _sweep(tmp_path, name, **spec):
    """A tiny sweep file. The searches below run one trial at a time (max_concurrent=1): one worker process runs
    them all, where two side by side would each import torch, zoo and Ray (~7 s of CPU) for 6 steps of training."""
    body = {"name": name, "base": {"preset": "act_lam", "scale": "tiny", "data": "shapes",
                                   "overrides": ["eval.metrics=[util,probe]", "train.steps=6", "train.val_every=3",
                                                 "train.ckpt_every=3"]}, **spec}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(body))
    return path


def _runs(uri):
    client = mlflow.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=1000)
    parents = [r for r in runs if r.data.tags.get("zoo.role") == "parent"]
    children = [r for r in runs if r.data.tags.get("zoo.role") == "trial"]
    return client, parents, children


def _check_saved_view(client, parent, children):
    """The sweep's saved MLflow view (zoo/ui.py) names only columns its trials have, and groups by tags they have."""
    import json

    experiment = client.get_experiment(parent.info.experiment_id)
    state = json.loads(experiment.tags[f"mlflow.sharedViewState.{parent.data.tags['zoo.sweep']}"])
    assert "tags.`zoo.role` = 'trial'" in state["searchFilter"]  # no parent or pretrain run among the groups
    kinds = {"params": lambda r: r.data.params, "tags": lambda r: r.data.tags, "metrics": lambda r: r.data.metrics}
    for column in state["selectedColumns"]:
        kind, _, key = column.partition(".")
        if kind in kinds:
            assert all(key.strip("`") in kinds[kind](r) for r in children), f"no trial has {column}"
    for group in (state.get("groupBy") or {}).get("groupByKeys", []):
        assert group["mode"] == "tag" and all(group["groupByData"] in r.data.tags for r in children), group
    return state


def test_grid_sweep_one_parent_four_children(tmp_path, monkeypatch):
    monkeypatch.setenv("ZOO_ESTIMATE", "1")  # its time estimate is logged beside its wall time
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_grid", grid={"fdm": ["add", "at"], "seed": [0, 1]},
                  report={"metrics": ["util/U@1", "probe/mse"]})
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))  # its own estimate cache, calibrated by the dry run
    # with made-up step costs: test_estimate.py measures a calibration, this test that the sweep logs its estimate
    monkeypatch.setattr(estimate, "calibrate", lambda run, frozen: {
        "step_s": 0.01, "val_batch_s": 0.01, "eval_fixed_s": 1.0, "eval_window_s": 0.01, "load": 1.0,
        "matmul_gflops": 50.0, "skipped": []})
    assert run(str(path), tracking_uri=uri, is_dry_run=True) == 0
    assert run(str(path), tracking_uri=uri) == 0
    client, parents, children = _runs(uri)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert {"sweep/estimate_min", "sweep/matmul_gflops", "sweep/session_min"} <= set(parents[0].data.metrics)
    assert sorted(r.info.run_name for r in children) == ["fdm=add seed=0", "fdm=add seed=1", "fdm=at seed=0",
                                                        "fdm=at seed=1"]
    for r in children:
        assert r.info.status == "FINISHED"
        assert r.data.tags["mlflow.parentRunId"] == parents[0].info.run_id
        assert r.data.tags["zoo.sweep"] == "t_grid" and r.data.tags["zoo.trial_id"] and r.data.tags["zoo.config_hash"]
        assert r.data.tags["fdm"] in ("add", "at") and r.data.tags["seed"] in ("0", "1")
        assert {"util/U_1", "probe/mse", "val/rec_loss"} <= set(r.data.metrics)
        assert "checkpoint/model.safetensors" in {a.path for a in client.list_artifacts(r.info.run_id, "checkpoint")}
        assert len(r.inputs.dataset_inputs) == 1 and r.data.tags["mlflow.source.name"] == "zoo"
    tables = [a.path for a in client.list_artifacts(parents[0].info.run_id, "tables")]
    assert tables == ["tables/t_grid.md"]
    assert _check_saved_view(client, parents[0], children)["groupBy"]["groupByKeys"] == [
        {"mode": "tag", "groupByData": "fdm"}]


@pytest.mark.slow  # a real Tune search: test-fast keeps the grid sweep
def test_optuna_search_logs_sampled_weights(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_search", max_concurrent=1, search={
        "metric": "probe/mse", "mode": "min", "num_samples": 3,
        "space": {"loss.lambda_g": {"type": "loguniform", "low": 0.01, "high": 0.5},
                  "loss.lambda_v": {"type": "uniform", "low": 0.0, "high": 0.1}}})
    assert run(str(path), tracking_uri=uri) == 0
    _, _, children = _runs(uri)
    assert len(children) == 3
    sampled = {(r.data.params["loss.lambda_g"], r.data.params["loss.lambda_v"]) for r in children}
    assert len(sampled) == 3  # three different points
    for g, v in sampled:
        assert 0.01 <= float(g) <= 0.5 and 0.0 <= float(v) <= 0.1


@pytest.mark.slow  # a real Tune search: test-fast keeps the grid sweep
def test_a_search_on_the_validation_probe_with_a_chosen_sampler(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_probe_search", max_concurrent=1, search={
        "metric": "val/probe_r2", "mode": "max", "num_samples": 2, "sampler": "random", "seed": 3,
        "space": {"loss.lambda_g": {"type": "uniform", "low": 0.01, "high": 0.5, "q": 0.01},
                  "fdm.depth": {"type": "int", "low": 1, "high": 2}}})
    assert run(str(path), tracking_uri=uri) == 0
    client, _, children = _runs(uri)
    assert len(children) == 2
    for r in children:
        history = client.get_metric_history(r.info.run_id, "val/probe_r2")
        assert [m.step for m in history] == [3, 6]  # at every validation, each point with its own time
        assert math.isfinite(history[-1].value) and history[-1].value <= 1.0  # R², tiny: may be far below 0
        assert round(float(r.data.params["loss.lambda_g"]) / 0.01, 6).is_integer()
        assert r.data.params["fdm.depth"] in ("1", "2")
        assert client.download_artifacts(r.info.run_id, "config.yaml", str(tmp_path / r.info.run_id))


@pytest.mark.parametrize("param, problem", [
    ({"type": "loguniform", "low": 0.0, "high": 0.5}, "a log scale needs low > 0"),
    ({"type": "int", "low": 0.5, "high": 3}, "whole-number bounds"),
    ({"type": "logunifrom", "low": 0.1, "high": 0.5}, "did you mean 'loguniform'"),
    ({"type": "uniform", "low": 0.1, "high": 0.5, "q": -1}, "q must be > 0"),
    ({"type": "loguniform", "low": 0.1, "high": 0.5, "q": 0.1}, "Optuna quantises no log scale"),
])
def test_search_distributions_are_checked_before_anything_runs(tmp_path, param, problem):
    path = _sweep(tmp_path, "t_bad_space", search={"metric": "val/probe_r2", "mode": "max", "num_samples": 2,
                                                   "space": {"loss.lambda_g": param}})
    with pytest.raises(ConfigError, match=problem):
        load(str(path))
    with pytest.raises(ConfigError, match="sampler='tpee'.*did you mean 'tpe'"):
        load(str(_sweep(tmp_path, "t_bad_sampler", search={"metric": "val/probe_r2", "sampler": "tpee",
                                                             "space": {"loss.lambda_g": {"low": 0.1, "high": 0.5}}})))


@pytest.mark.slow  # a second real Tune sweep (~65 s): test-fast keeps the grid sweep
def test_a_failed_trial_does_not_stop_the_others(tmp_path, capsys):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_fail", grid={"train.lr": [0.001, 1e30]})  # a valid config whose loss diverges
    assert run(str(path), tracking_uri=uri) == 1
    client, _, children = _runs(uri)
    status = {r.info.run_name: r.info.status for r in children}
    assert status == {"train.lr=0.001": "FINISHED", "train.lr=1e+30": "FAILED"}
    failed = next(r for r in children if r.info.status == "FAILED")
    assert "loss is" in failed.data.tags["zoo.error"]
    logs = {a.path for a in client.list_artifacts(failed.info.run_id, "logs")}
    assert "logs/error.txt" in logs  # Tune's traceback, and the trial's own output, kept with its run
    error_txt = client.download_artifacts(failed.info.run_id, "logs/error.txt", str(tmp_path / "dl"))
    with open(error_txt) as text:
        assert "TrainingDiverged" in text.read()
    out, err = capsys.readouterr()
    assert "train.lr=1e+30" in err and "Traceback" not in out + err  # one line per failed trial, and its error file
    line = next(x for x in out.splitlines() if x.startswith("[sweep] trial train.lr=1e+30 failed"))
    assert "TrainingDiverged" in line or "loss is" in line
    frames = out[out.index(line):].splitlines()[1:4]  # then the innermost frames of its traceback
    assert frames and all(f.startswith("    ") for f in frames) and 'File "' in frames[0], frames


@pytest.mark.parametrize("spec,message", [
    ({"grid": {"fdm": ["add"]}, "gird": {}}, r"sweep\.gird: Key 'gird' not in 'SweepSpec'"),
    ({"grid": {"fdm": ["add", "atx"]}}, r"unknown fdm 'atx': did you mean 'at'\?"),
    ({"grid": {"fdm": []}}, r"sweep\.grid\.fdm is empty"),
    ({"grid": {"loss.lambda_v": [0.01, -1.0]}}, r"loss\.lambda_v=-1\.0 is negative"),
    # a cut meant for a named axis, given under the key its values set: a second axis, not a cut
    ({"grid": {"variant": [{"name": "a", "preset": "act_lam"}], "preset": ["baseline"]}},
     r"the axes '(variant|preset)' and '(variant|preset)' both set preset: drop one .*grid\.variant=\[\.\.\.\]"),
])
def test_bad_sweep_files_are_rejected_up_front(tmp_path, spec, message):
    path = _sweep(tmp_path, "t_bad", **spec)
    with pytest.raises(ConfigError, match=message) as err:
        load(str(path))
    assert "\n" not in str(err.value)


def test_missing_sweep_file_lists_known_sweeps():
    with pytest.raises(ConfigError, match=r"sweep file 'fdm_conditionin' not found.*did you mean 'fdm_conditioning'"):
        load("fdm_conditionin")


def test_gpu_request_on_a_cpu_machine_is_rejected_before_any_trial(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_gpu", grid={"seed": [0]}, resources={"cpu": 1, "gpu": 0.5})
    with pytest.raises(ConfigError, match="resources.gpu=0.5 but the Ray cluster has no GPUs: use gpu: auto"):
        run(str(path), tracking_uri=uri)
    _, _, children = _runs(uri)
    assert children == []


def test_named_grid_values_label_the_trial_and_expand_to_their_overrides(tmp_path):
    from zoo.sweep.spec import trials

    path = _sweep(tmp_path, "t_named", grid={"rung": [{"name": "small", "fdm": "add", "loss.lambda_v": 0.0},
                                                      {"fdm": "at"}], "seed": [0]})
    named, plain = trials(load(str(path)))
    assert named.name == "rung=small seed=0" and named.overrides == ["fdm=add", "loss.lambda_v=0.0", "seed=0"]
    assert plain.name == "fdm=at seed=0"


def test_a_cut_grid_runs_its_rows_and_skips_the_others_claims(capsys):
    spec = load("fdm_conditioning", ["grid.fdm=[add,at]", "base.scale=tiny"])
    assert spec.grid["fdm"] == ["add", "at"]
    assert "skipped: concat, xattn, adaln" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="unknown row 'att'"):  # a typo in the file's own rows stays an error
        load("fdm_conditioning", ["grid.fdm=[add,at]", "report.claims=[att > add on util/U@8]"])
    with pytest.raises(ConfigError, match="no value named 'minimall'.*did you mean 'minimal'"):
        load("learning_ladder", ["grid.rung=[minimall]"])
    assert [t.name for t in trials(load("learning_ladder", ["grid.rung=[minimal,+aq_idm]", "grid.seed=[0]"]))] == [
        "rung=minimal seed=0", "rung=+aq_idm seed=0"]


@pytest.mark.slow
def test_resume_after_the_driver_is_killed(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_kill", grid={"fdm": ["add", "at"], "seed": [0, 1]}, max_concurrent=1)
    body = yaml.safe_load(path.read_text())
    body["base"]["overrides"] = ["eval.metrics=[util]", "train.steps=60", "train.val_every=5", "train.ckpt_every=5"]
    path.write_text(yaml.safe_dump(body))
    cmd = [sys.executable, "-m", "zoo.cli", "sweep", str(path), "--tracking-uri", uri]
    with open(tmp_path / "driver.log", "w") as log:  # the child keeps its own copy of the descriptor
        driver = subprocess.Popen(cmd, cwd=tmp_path, start_new_session=True, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.time() + 240
    try:
        # Read the driver's own progress line, not the store: polling SQLite while the driver creates it races.
        while "1/4 done" not in (tmp_path / "driver.log").read_text():
            if time.time() > deadline or driver.poll() is not None:
                pytest.fail("no trial finished in time; driver log:\n" + (tmp_path / "driver.log").read_text()[-3000:])
            time.sleep(0.5)
        time.sleep(6)  # the second trial is now part-way through training
    finally:
        os.killpg(driver.pid, signal.SIGKILL)  # the driver and everything it started, as a crash would
        driver.wait()
    _, _, before = _runs(uri)
    finished = {r.info.run_name: r.info.run_id for r in before if r.info.status == "FINISHED"}
    steps_before = {r.info.run_name: len(mlflow.MlflowClient(uri).get_metric_history(r.info.run_id, "train/loss"))
                    for r in before}
    assert subprocess.run(cmd + ["--resume"], cwd=tmp_path, timeout=300, check=False).returncode == 0
    client, _, after = _runs(uri)
    assert len(after) == 4 and all(r.info.status == "FINISHED" for r in after)
    by_name = {r.info.run_name: r for r in after}
    for name, run_id in finished.items():
        assert by_name[name].info.run_id == run_id  # same run, reopened nowhere
        history = client.get_metric_history(run_id, "train/loss")
        assert len(history) == steps_before[name]  # it did not train again
    for r in after:
        steps = [m.step for m in client.get_metric_history(r.info.run_id, "train/loss")]
        assert sorted(steps) == list(range(10, 61, 10)), (r.info.run_name, steps)  # each step once, none lost


def _parent(uri: str, best: dict | None = None) -> str:
    """A sweep's parent run in the store at uri, with the best trial a driver before this one tagged."""
    client = mlflow.MlflowClient(uri)
    run_id = client.create_run(client.get_experiment_by_name("lam-zoo").experiment_id).info.run_id
    for metric, (value, trial) in (best or {}).items():
        client.log_metric(run_id, f"best/{metric_key(metric)}", value)
        client.set_tag(run_id, Tag.BEST_TRIAL, trial)
    return run_id


def test_the_eta_of_a_resumed_sweep_counts_only_the_trials_it_ended(tmp_path, capsys, monkeypatch, fake_store):
    from types import SimpleNamespace

    from zoo.sweep.callback import MlflowSweepCallback

    spec = load(str(_sweep(tmp_path, "t_eta", grid={"seed": list(range(10))})))
    callback = MlflowSweepCallback(fake_store, "0", _parent(fake_store), spec, str)
    clock = [1000.0]
    monkeypatch.setattr("zoo.sweep.callback.time.time", lambda: clock[0])
    callback.setup()
    status = ["TERMINATED"] * 6 + ["RUNNING"] * 2 + ["PENDING"] * 2  # 6 ended before this session
    callback._progress([SimpleNamespace(status=s) for s in status])
    clock[0] += 120  # one more trial ends two minutes later: three are left, at two minutes each
    status[6] = "TERMINATED"
    callback._progress([SimpleNamespace(status=s) for s in status])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].endswith("ETA ?") and lines[1].startswith("[sweep] 7/10 done, 1 running"), lines
    assert lines[1].endswith("ETA 6.0 min"), lines


def test_a_resumed_sweep_keeps_the_best_trial_its_earlier_driver_found(tmp_path, capsys, fake_store):
    """Tune restores the callback as it was at the start: the best so far is read back from the parent, so a worse
    trial after a resume neither shows as the best nor replaces the parent's best-trial tag."""
    from types import SimpleNamespace

    from zoo.sweep.callback import MlflowSweepCallback

    spec = load(str(_sweep(tmp_path, "t_best", grid={"seed": [0, 1]}, report={"rows": ["seed"], "metrics": ["probe/r2"]})))
    parent = _parent(fake_store, {"probe/r2": (0.9, "seed=0")})
    callback = MlflowSweepCallback(fake_store, "0", parent, spec, str)
    callback.setup()
    callback._track_best(SimpleNamespace(config={"seed": 1}), {"probe/r2": 0.2})
    callback._progress([SimpleNamespace(status="TERMINATED"), SimpleNamespace(status="RUNNING")])
    assert "best probe/r2 0.9 (seed=0)" in capsys.readouterr().out
    assert mlflow.MlflowClient(fake_store).get_run(parent).data.tags[Tag.BEST_TRIAL] == "seed=0"


@pytest.mark.slow  # a real Tune search: test-fast keeps the grid sweep
def test_seeds_inside_a_search_and_the_best_trial_on_the_parent(tmp_path):
    """grid: {seed: [...]} with a search: each sampled point trains once per seed (Tune's Repeater tells Optuna the
    mean); the parent run names its best trial and that trial's sampled values."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_seeded_search", max_concurrent=1, grid={"seed": [0, 1]}, search={
        "metric": "val/probe_r2", "mode": "max", "num_samples": 2, "sampler": "random",
        "space": {"loss.lambda_g": {"type": "uniform", "low": 0.01, "high": 0.5}}})
    assert run(str(path), tracking_uri=uri) == 0
    client, parents, children = _runs(uri)
    assert len(children) == 4
    assert "params.`loss.lambda_g`" in _check_saved_view(client, parents[0], children)["selectedColumns"]
    by_point = {}
    for r in children:
        point, seed = r.info.run_name.rsplit(" seed=", 1)
        assert r.data.params["seed"] == seed and r.data.tags["seed"] == seed
        by_point.setdefault(point, set()).add((seed, r.data.params["loss.lambda_g"]))
    assert len(by_point) == 2 and all(len(s) == 2 and len({g for _, g in s}) == 1 for s in by_point.values())
    tags = parents[0].data.tags
    best = next(r for r in children if r.info.run_id == tags["zoo.best_run_id"])
    assert tags["zoo.best_trial"] == best.info.run_name
    assert tags["zoo.best.loss.lambda_g"] == best.data.params["loss.lambda_g"]
    assert parents[0].data.metrics["best/val/probe_r2"] == max(r.data.metrics["val/probe_r2"] for r in children)


@pytest.mark.slow  # a real Tune search: test-fast keeps the grid sweep
def test_a_multi_objective_search(tmp_path, capsys):
    """metric and mode as lists: Optuna searches both objectives, the table marks the Pareto front."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    path = _sweep(tmp_path, "t_pareto", max_concurrent=1, search={
        "metric": ["val/rec_loss", "val/probe_r2"], "mode": ["min", "max"], "num_samples": 2, "sampler": "random",
        "space": {"loss.lambda_g": {"type": "uniform", "low": 0.01, "high": 0.5}}})
    assert run(str(path), tracking_uri=uri) == 0
    _, _, children = _runs(uri)
    assert len(children) == 2 and all(r.info.status == "FINISHED" for r in children)
    assert "Pareto front on val/rec_loss (min), val/probe_r2 (max): " in capsys.readouterr().out
