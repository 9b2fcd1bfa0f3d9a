"""`zoo train`: MLflow logging, resume equivalence, NaN handling."""
import dataclasses
import itertools

import mlflow
import pytest
import torch

from zoo import checkpoint
from zoo.evaluate import probe_on_data
from zoo.store.tracker import MlflowTracker
from zoo.train import TrainingDiverged, train

FAST_EVAL = "eval.metrics=[probe,util,rollout,spectrum]"


def _store(tmp_path):
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


def test_tiny_train_logs_every_metric(tiny, tmp_path, quick_umap):
    cfg = tiny(f"train.run_dir={tmp_path / 'run'}")
    tracker = MlflowTracker(_store(tmp_path))
    result = train(cfg, tracker, progress=False)
    run = mlflow.MlflowClient(_store(tmp_path)).get_run(result.run_id)
    assert run.info.status == "FINISHED"
    m = run.data.metrics
    for key in ("val/rec_loss", "val/grid_loss", "val/action_loss", "probe/mse", "probe/mse_std", "util/U_1",
                "util/E_action_1", "util/E_constant_1", "rollout/mse_1", "tf/mse", "spectrum/rankme",
                "eff/params_trainable", "eff/params_frozen", "eff/gflops_per_frame", "eff/peak_mem_mb",
                "eff/frames_per_s"):
        assert key in m, key
    # the first training log carries the machine's use, under the names of the MLflow UI's System metrics tab
    assert 0 <= m["system/cpu_utilization_percentage"] <= 100 and m["system/process_memory_rss_megabytes"] > 0
    artifacts = {a.path for a in mlflow.MlflowClient(_store(tmp_path)).list_artifacts(result.run_id)}
    assert "config.yaml" in artifacts and "eval_notes.txt" in artifacts  # notes say why U@8 etc. are absent
    figures = {a.path for a in mlflow.MlflowClient(_store(tmp_path)).list_artifacts(result.run_id, "figures")}
    assert {"figures/spectrum.png", "figures/attention.png", "figures/umap.png"} <= figures
    tags = run.data.tags
    assert tags["preset"] == "act_lam" and tags["idm"] == "aq" and tags["fdm"] == "at" and tags["scale"] == "tiny"
    assert run.data.params["idm.name"] == "aq" and run.data.params["loss.lambda_r"] == "2.0"


def _weights(run_dir):
    return checkpoint.load_weights(checkpoint.latest(run_dir))


def test_resume_gives_the_same_weights_as_an_uninterrupted_run(tiny, tmp_path):
    straight = tiny("train.steps=12", "train.ckpt_every=4", f"train.run_dir={tmp_path / 'a'}", "eval.metrics=[]")
    train(straight, progress=False)
    first = tiny("train.steps=8", "train.ckpt_every=4", f"train.run_dir={tmp_path / 'b'}", "eval.metrics=[]")
    train(first, progress=False)  # "interrupted" at step 8
    rest = tiny("train.steps=12", "train.ckpt_every=4", f"train.run_dir={tmp_path / 'b'}", "eval.metrics=[]")
    assert train(rest, resume=True, progress=False).step == 12
    a, b = _weights(tmp_path / "a"), _weights(tmp_path / "b")
    assert a.keys() == b.keys()
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_a_run_killed_mid_schedule_resumes_to_the_same_weights(tiny, tmp_path, schedule):
    import shutil

    args = ("train.steps=12", "train.ckpt_every=4", f"train.schedule={schedule}", "eval.metrics=[]")
    train(tiny(*args, f"train.run_dir={tmp_path / 'a'}"), progress=False)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    shutil.rmtree(tmp_path / "b" / "step-0000012")  # as if killed after step 8 of 12
    (tmp_path / "b" / "latest").write_text("step-0000008")
    assert train(tiny(*args, f"train.run_dir={tmp_path / 'b'}"), resume=True, progress=False).step == 12
    a, b = _weights(tmp_path / "a"), _weights(tmp_path / "b")
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)


def test_the_cosine_schedule_decays_from_lr_to_zero_over_the_run():
    from zoo.config import TrainConfig
    from zoo.train import learning_rate

    t = TrainConfig(steps=100, batch_size=1, lr=1e-3, betas=[0.9, 0.999], weight_decay=0, grad_clip=1,
                    schedule="cosine", val_every=1, val_windows=1, ckpt_every=1, bf16=False, compile=False,
                    threads=1, run_dir=None, init_from=None, init_parts=[], freeze=[])
    lrs = [learning_rate(t, step) for step in range(101)]
    assert lrs[0] == 1e-3 and lrs[50] == pytest.approx(5e-4) and lrs[100] == pytest.approx(0, abs=1e-12)
    assert all(a > b for a, b in itertools.pairwise(lrs))
    t = dataclasses.replace(t, schedule="constant")
    assert {learning_rate(t, step) for step in range(101)} == {1e-3}


def test_nan_loss_fails_the_run_and_keeps_the_checkpoint(tiny, tmp_path, monkeypatch):
    import zoo.train as zt

    real = zt.lam_loss
    calls = {"n": 0}

    def poisoned(out, cfg):
        calls["n"] += 1
        loss, terms = real(out, cfg)
        return (loss * float("nan") if calls["n"] > 6 else loss), terms

    monkeypatch.setattr(zt, "lam_loss", poisoned)
    cfg = tiny("train.steps=20", "train.ckpt_every=3", "train.val_every=100", f"train.run_dir={tmp_path / 'run'}")
    tracker = MlflowTracker(_store(tmp_path))
    with pytest.raises(TrainingDiverged, match=r"loss is nan at step 6.*last good checkpoint: .*step-0000006"):
        train(cfg, tracker, progress=False)
    run = mlflow.MlflowClient(_store(tmp_path)).get_run(tracker.run_id)
    assert run.info.status == "FAILED" and "loss is nan" in run.data.tags["zoo.error"]
    assert checkpoint.latest(tmp_path / "run").name == "step-0000006"


def test_corrupt_checkpoint_is_one_clear_error(tiny, tmp_path):
    cfg = tiny("train.steps=2", "train.ckpt_every=2", f"train.run_dir={tmp_path / 'run'}", "eval.metrics=[]")
    train(cfg, progress=False)
    last = checkpoint.latest(tmp_path / "run")
    (last / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint loads in full.*model.safetensors is "
                                                         "truncated or not a safetensors file"):
        train(tiny("train.steps=4", f"train.run_dir={tmp_path / 'run'}", "eval.metrics=[]"), resume=True,
              progress=False)


def test_parts_initialised_from_a_checkpoint_and_frozen(tiny, tmp_path):
    pre = tiny("train.steps=2", f"train.run_dir={tmp_path / 'pre'}", "eval.metrics=[]")
    train(pre, progress=False)
    saved = _weights(tmp_path / "pre")
    cfg = tiny("train.steps=3", f"train.run_dir={tmp_path / 'post'}", "eval.metrics=[]",
               f"train.init_from={tmp_path / 'pre'}", "train.init_parts=[adapter,idm]", "train.freeze=[adapter,idm]")
    train(cfg, progress=False)
    after = _weights(tmp_path / "post")
    for key in saved:
        if key.startswith(("adapter.", "idm.")):
            torch.testing.assert_close(after[key], saved[key], rtol=0, atol=0)
    assert any(not torch.equal(after[k], saved[k]) for k in saved if k.startswith("fdm."))


def test_zoo_eval_logs_into_the_trained_run(tiny, tmp_path):
    from zoo.commands.eval import main as eval_main

    cfg = tiny("train.steps=2", f"train.run_dir={tmp_path / 'run'}", "eval.metrics=[]")
    result = train(cfg, MlflowTracker(_store(tmp_path)), progress=False)
    assert eval_main(result.run_id, ["probe", "spectrum"], _store(tmp_path)) == 0
    run = mlflow.MlflowClient(_store(tmp_path)).get_run(result.run_id)
    assert {"probe/mse", "spectrum/rankme"} <= set(run.data.metrics) and run.info.status == "FINISHED"
    assert eval_main(str(tmp_path / "run"), ["probe"], _store(tmp_path)) == 0  # a run directory works too


def test_zoo_eval_unknown_target_is_one_line(tmp_path):
    from registry import ConfigError
    from zoo.commands.eval import main as eval_main

    with pytest.raises(ConfigError, match="neither a checkpoint path nor a run"):
        eval_main("deadbeef", None, _store(tmp_path))


def test_probe_on_push_t_held_out_windows(tiny, tmp_path):
    pytest.importorskip("gym_pusht")
    cfg = tiny("train.steps=2", f"train.run_dir={tmp_path / 'run'}", "eval.metrics=[probe]", "eval.probe_data=pusht",
               "data.episodes=8")
    result = train(cfg, progress=False)
    assert {"probe/mse", "probe/pusht/mse", "probe/pusht/mse_std"} <= set(result.metrics)


def test_probe_on_another_dataset_takes_its_action_space(tiny):
    """benchmarks/probe_actions.py: the same model probed on Push-T's absolute targets and on its deltas."""
    pytest.importorskip("gym_pusht")
    from zoo.config import build_lam

    cfg = tiny("eval.metrics=[probe]")
    lam = build_lam(cfg).eval()
    absolute = probe_on_data(lam, cfg, "pusht", torch.device("cpu"))
    delta = probe_on_data(lam, cfg, "pusht", torch.device("cpu"), ["data.action=delta"])
    assert {"probe/r2", "probe/r2_random_idm", "probe/r2_delta_f"} <= set(absolute) == set(delta)
    assert absolute["probe/r2_delta_f"] != delta["probe/r2_delta_f"]  # other targets, same features
