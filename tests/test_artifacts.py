"""Runs carry what a second machine needs: the final checkpoint as an artifact, MLflow's system tags, the dataset
input; `zoo eval runs:/<id>` works from a state folder that never trained it; MLFLOW_* variables are honoured."""
import shutil

import mlflow
import pytest

from zoo.cli import main


def _train(tmp_path, monkeypatch, *extra):
    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "trainer"))
    uri = f"sqlite:///{tmp_path / 'store' / 'mlflow.db'}"
    assert main(["train", "scale=tiny", "train.steps=4", "train.val_every=2", "eval.metrics=[probe]",
                 "--tracking-uri", uri, *extra]) == 0
    client = mlflow.MlflowClient(uri)
    (run,) = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id])
    return uri, client, run


@pytest.mark.parametrize("freeze", [[], ["adapter", "idm"]], ids=["all trained", "parts frozen"])
def test_a_run_reloads_from_the_store_alone(tmp_path, monkeypatch, capsys, freeze):
    uri, client, run = _train(tmp_path, monkeypatch, f"train.freeze=[{','.join(freeze)}]")
    assert {a.path for a in client.list_artifacts(run.info.run_id, "checkpoint")} == {
        "checkpoint/model.safetensors", "checkpoint/optim.safetensors", "checkpoint/state.json"}
    tags = run.data.tags
    assert tags["mlflow.user"] and tags["mlflow.source.name"] == "zoo" and "git_commit" not in tags
    (dataset,) = run.inputs.dataset_inputs
    assert dataset.dataset.name.startswith("shapes") and len(dataset.dataset.digest) == 36
    probe = run.data.metrics["probe/mse"]

    shutil.rmtree(tmp_path / "trainer")  # the training machine's state is gone: only the store remains
    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "second"))
    capsys.readouterr()
    assert main(["eval", f"runs:/{run.info.run_id}", "--metrics", "probe", "--tracking-uri", uri]) == 0
    assert (tmp_path / "second" / ".cache" / "downloads" / run.info.run_id / "checkpoint" / "state.json").is_file()
    history = client.get_metric_history(run.info.run_id, "probe/mse")
    # the same model, re-evaluated to the bit: reloaded with its frozen parts frozen, it runs the same kernels
    assert [m.value for m in history] == [probe, probe]


def test_unknown_run_and_a_run_without_checkpoint_are_one_line(tmp_path, monkeypatch, capfd):
    uri, client, run = _train(tmp_path, monkeypatch)
    missing = "0" * 32
    assert main(["eval", f"runs:/{missing}", "--tracking-uri", uri]) == 2
    assert f"runs:/{missing}: no such run" in capfd.readouterr().err
    bare = client.create_run(run.info.experiment_id).info.run_id  # no checkpoint artifact, no run dir
    assert main(["eval", bare, "--tracking-uri", uri]) == 2
    err = capfd.readouterr().err
    assert f"runs:/{bare} has no checkpoint artifact" in err and len(err.strip().splitlines()) == 1


def test_mlflow_environment_variables_are_honoured(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'env' / 'mlflow.db'}"
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv("MLFLOW_EXPERIMENT_NAME", "my-team")
    assert main(["train", "scale=tiny", "train.steps=2", "eval.metrics=[]"]) == 0
    client = mlflow.MlflowClient(uri)
    assert len(client.search_runs([client.get_experiment_by_name("my-team").experiment_id])) == 1
    assert not (tmp_path / "mlruns").exists()  # not the default store
