"""The MLflow store is the record; local folders (run dirs, the pretrain cache, sweep state) are caches of it.

A new store, a deleted one, or a switch between two live stores never leaves a run without what its trials ask for.
"""
import shutil
import sqlite3

import mlflow
import pytest
import yaml

from registry import ConfigError
from zoo import checkpoint
from zoo.store.backend import init_store
from zoo.store.runs import CHECKPOINT_ARTIFACT
from zoo.store.tracker import MlflowTracker
from zoo.store.uri import artifact_root
from zoo.sweep.run import run
from zoo.train import train

FEW = ["train.steps=4", "train.val_every=2", "train.ckpt_every=2"]


def _runs(uri):
    client = mlflow.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=100)
    return client, {r.data.tags.get("zoo.role"): r for r in runs if r.data.tags.get("zoo.role") != "trial"}, \
        [r for r in runs if r.data.tags.get("zoo.role") == "trial"]


def _points(client, run):
    """Every (metric key, step) of a run: what a store holds of it."""
    return {(key, m.step) for key in run.data.metrics for m in client.get_metric_history(run.info.run_id, key)}


def _sweep_ok(uri):
    client, by_role, trials = _runs(uri)
    pretrain = by_role["pretrain"]
    assert pretrain.info.status == "FINISHED" and [r.info.status for r in trials] == ["FINISHED"]
    assert client.list_artifacts(pretrain.info.run_id, CHECKPOINT_ARTIFACT), "the pretrain run has no checkpoint"
    return _points(client, pretrain), _points(client, trials[0])


def _schema(db):
    """Each table's columns and the migration it stands at: what MLflow reads of a store's shape."""
    with sqlite3.connect(db) as con:
        tables = [t for (t,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        return {t: con.execute(f"PRAGMA table_info('{t}')").fetchall() for t in tables}, \
            con.execute("SELECT * FROM alembic_version").fetchall()


def test_a_new_store_is_copied_from_a_migrated_template_and_a_damaged_template_is_made_anew(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    reference = tmp_path / "migrated.db"  # as MLflow makes a store, all its migrations in place
    mlflow.MlflowClient(f"sqlite:///{reference}").search_experiments()
    template = None
    for name in ("first", "copied", "damaged"):
        if name == "damaged":
            template.write_bytes(b"not a database")
        uri = f"sqlite:///{tmp_path / name / 'mlflow.db'}"
        init_store(uri)
        template = template or next((tmp_path / "cache" / "lam-zoo").glob("mlflow-*-empty.db"))
        assert _schema(tmp_path / name / "mlflow.db") == _schema(reference), name
        experiments = {e.name: e.artifact_location for e in mlflow.MlflowClient(uri).search_experiments()}
        assert experiments == {"lam-zoo": artifact_root(uri), "Default": str(tmp_path / "mlruns" / "0")}, name
    assert not template.exists()  # the damaged one is gone: the next new store makes it anew, as "first" did


@pytest.mark.slow
def test_a_sweep_on_a_new_store_a_deleted_one_and_a_switch_between_two(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "home"))  # the caches these runs share, and nothing else
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    sweep = tmp_path / "t_stores.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "t_stores", "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[util]", *FEW]},
        "pretrain": {"overrides": ["eval.metrics=[probe]", *FEW], "freeze": ["adapter", "idm"]},
        "grid": {"fdm": ["add"]}}))
    store_a, store_b = tmp_path / "a", tmp_path / "b"
    uri_a, uri_b = f"sqlite:///{store_a / 'mlflow.db'}", f"sqlite:///{store_b / 'mlflow.db'}"
    assert run(str(sweep), tracking_uri=uri_a) == 0
    first = _sweep_ok(uri_a)

    shutil.rmtree(store_a)  # `rm -rf mlruns`: the same URI, a new store; the pretrain cache is still on disk
    assert run(str(sweep), tracking_uri=uri_a) == 0
    assert "training afresh" in capsys.readouterr().out
    assert _sweep_ok(uri_a) == first  # every metric point again, none skipped as "already done"

    assert run(str(sweep), tracking_uri=uri_b) == 0  # a second live store
    assert _sweep_ok(uri_b) == first
    assert run(str(sweep), tracking_uri=uri_a) == 0  # and back: A's own pretrain run is reused from A
    assert "reusing the pretrained stage" in capsys.readouterr().out
    client = mlflow.MlflowClient(uri_a)
    pretrains = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id],
                                   "tags.`zoo.role` = 'pretrain'")
    assert len(pretrains) == 1

    # --resume after the switch: each store resumes its own last session; a store it never ran on is one line
    assert run(str(sweep), tracking_uri=uri_b, resume=True) == 0
    with pytest.raises(ConfigError, match=r"no earlier run on .*default\.db.*it ran on .*a/mlflow\.db"):
        run(str(sweep), tracking_uri=f"sqlite:///{tmp_path / 'default.db'}", resume=True)
    with pytest.raises(ConfigError, match="pass that as --tracking-uri"):
        run(str(sweep), resume=True)  # two stores and none named: which one is not guessed
    shutil.rmtree(store_b)
    with pytest.raises(ConfigError, match="is not in .*b/mlflow.db .*the store was deleted"):
        run(str(sweep), tracking_uri=uri_b, resume=True)


def test_zoo_train_resume_on_a_new_store_trains_afresh_and_logs_its_checkpoint(tmp_path, tiny, monkeypatch):
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    cfg = tiny("train.steps=4", "train.ckpt_every=2", "eval.metrics=[]")
    uri = f"sqlite:///{tmp_path / 'store' / 'mlflow.db'}"
    first = train(cfg, MlflowTracker(uri), progress=False)
    assert checkpoint.owner(first.run_dir) == {"run_id": first.run_id, "store": uri}

    shutil.rmtree(tmp_path / "store")
    second = train(cfg, MlflowTracker(uri), resume=True, progress=False)
    assert second.run_dir == first.run_dir and second.run_id != first.run_id
    assert second.note and "training afresh" in second.note
    client = mlflow.MlflowClient(uri)
    assert client.list_artifacts(second.run_id, CHECKPOINT_ARTIFACT)
    assert len(client.get_metric_history(second.run_id, "train/loss")) == 1  # trained again, step 4 logged

    third = train(cfg, MlflowTracker(uri), resume=True, progress=False)  # its own run: resumed, nothing to train
    assert third.run_id == second.run_id and third.note is None


def test_a_finished_run_resumed_before_its_artifact_was_logged_still_gets_it(tmp_path, tiny, monkeypatch):
    """Killed between its last checkpoint and the artifact upload: --resume trains nothing and logs the artifact."""
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    cfg = tiny("train.steps=4", "train.ckpt_every=2", "eval.metrics=[]")
    tracker = MlflowTracker(f"sqlite:///{tmp_path / 'mlflow.db'}")
    tracker.finish = lambda *a, **k: None  # the kill: the run never finishes, nothing is uploaded
    result = train(cfg, tracker, progress=False)
    assert not tracker.client.list_artifacts(result.run_id, CHECKPOINT_ARTIFACT)
    resumed = train(cfg, MlflowTracker(tracker.uri), resume=True, progress=False)
    assert resumed.run_id == result.run_id
    assert tracker.client.list_artifacts(result.run_id, CHECKPOINT_ARTIFACT)


def test_a_fresh_run_in_a_used_run_dir_is_not_shadowed_by_older_checkpoints(tmp_path, tiny):
    train(tiny("train.steps=6", "train.ckpt_every=2", "eval.metrics=[]", f"train.run_dir={tmp_path}"), progress=False)
    train(tiny("train.steps=4", "train.ckpt_every=2", "eval.metrics=[]", f"train.run_dir={tmp_path}"), progress=False)
    assert checkpoint.latest(tmp_path).name == "step-0000004"


def test_trainers_share_the_cores(tmp_path, monkeypatch):
    """train.threads=0: each running trainer takes cores // trainers; a killed one's registration is dropped."""
    import subprocess
    import sys

    from zoo.cores import CoreShare

    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    monkeypatch.setenv("ZOO_CORES", "4")
    first = CoreShare()
    assert first.threads() == 4
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (first.folder / str(other.pid)).touch()  # a second trainer starts
        assert first.threads() == 2
    finally:
        other.kill()
        other.wait()
    assert first.threads() == 4 and not (first.folder / str(other.pid)).exists()  # it ended: its share comes back
    first.release()
    assert not first.mine.exists()


def test_the_pretrain_prints_its_progress(tmp_path, capsys):
    """The driver reads the pretrain task's train/loss back from the store: step, loss and ETA while it runs."""
    import time

    import ray

    from zoo.store.backend import init_store
    from zoo.sweep.pretrain import with_progress

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = mlflow.MlflowClient(uri)
    experiment = init_store(uri)
    parent = client.create_run(experiment, tags={"zoo.role": "parent"}).info.run_id
    child = client.create_run(experiment, tags={"zoo.role": "pretrain", "mlflow.parentRunId": parent}).info.run_id
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        @ray.remote
        def pretrain():
            for step in (10, 20, 30, 40):
                mlflow.MlflowClient(uri).log_metric(child, "train/loss", 1.0 / step, step=step)
                time.sleep(0.6)
            return "done"

        assert ray.get(with_progress(pretrain.remote(), uri, parent, steps=40, every=0.2)) == "done"
    finally:
        ray.shutdown()
    out = capsys.readouterr().out
    assert "[sweep] pretrain: step 10/40, loss 0.1000 | ETA ?" in out
    assert "[sweep] pretrain: step 30/40" in out and "min" in out.split("step 30/40")[1].splitlines()[0]


@pytest.mark.slow
def test_a_rerun_on_one_machine_gives_the_same_numbers(tmp_path, monkeypatch):
    """The same sweep run twice on fresh stores (so the pretrain and every trial train again): every metric of
    every run is equal, bit for bit. Batches and dropout are functions of (seed, step), the workers' thread counts
    are fixed by the sweep's resources, and the pretrain's by the node's cores. System metrics and timings aside."""
    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "home"))
    sweep = tmp_path / "t_rerun.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "t_rerun", "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[util,probe]",
                                                                                          *FEW]},
        "pretrain": {"overrides": ["eval.metrics=[probe]", *FEW], "freeze": ["adapter", "idm"]},
        "grid": {"fdm": ["add", "at"], "seed": [0, 1]}}))

    def numbers(uri):
        _, by_role, trials = _runs(uri)
        return {r.info.run_name: {k: v for k, v in r.data.metrics.items() if not k.startswith("system/")}
                for r in [by_role["pretrain"], *trials]}

    runs = []
    for store in ("first", "second"):
        uri = f"sqlite:///{tmp_path / store / 'mlflow.db'}"
        assert run(str(sweep), tracking_uri=uri) == 0
        runs.append(numbers(uri))
    assert len(runs[0]) == 5 and runs[0] == runs[1]
