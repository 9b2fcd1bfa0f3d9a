"""The GPU half of "Ray schedules GPU sweeps", on a CPU machine: a local Ray cluster that declares 2 GPUs runs a sweep
with `resources: {gpu: 0.5}`. Ray schedules by the declared GPUs; ZOO_FAKE_GPUS=1 on the node makes each worker
train on the CPU what Ray scheduled on a GPU share (zoo/sweep/worker.py `worker_device`)."""
import os
import secrets
import subprocess
import tempfile
from pathlib import Path

import mlflow
import pytest
import yaml
from test_cluster import BIN, free_port, ray_nodes, start, stop, wait_for

FEW = ["train.steps=40", "train.val_every=20", "train.ckpt_every=20"]  # long enough for the four to overlap
FEWER = ["train.steps=4", "train.val_every=2", "train.ckpt_every=2"]  # the pretrain: only where it ran is checked


def most_at_once(runs) -> int:
    """The largest number of runs whose [start, end) intervals overlap."""
    edges = sorted([(r.info.start_time, 1) for r in runs] + [(r.info.end_time, -1) for r in runs])
    best = now = 0
    for _, step in edges:
        now += step
        best = max(best, now)
    return best


@pytest.mark.slow
def test_a_sweep_on_declared_gpus_shares_them(tmp_path):
    short = Path(tempfile.mkdtemp(prefix="zg", dir="/tmp"))  # Ray's socket paths must stay short
    port = free_port()
    address = f"127.0.0.1:{port}"
    base = {k: v for k, v in os.environ.items() if not k.startswith(("RAY_", "ZOO_", "MLFLOW_", "CUDA_"))}
    base.update(RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32),
                ZOO_HOME=str(tmp_path))
    log = tmp_path / "head.log"
    head = start([str(BIN / "ray"), "start", "--head", "--block", f"--port={port}", "--node-ip-address=127.0.0.1",
                  "--num-cpus=4", "--num-gpus=2", "--include-dashboard=false", f"--temp-dir={short}"],
                 {**base, "ZOO_FAKE_GPUS": "1"}, log)
    try:
        wait_for(lambda: ray_nodes(address, base) >= 1, "the Ray head", [log])
        sweep = tmp_path / "t_gpus.yaml"
        sweep.write_text(yaml.safe_dump({
            "name": "t_gpus", "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[util]", *FEW]},
            "pretrain": {"overrides": ["eval.metrics=[probe]", *FEWER], "freeze": ["adapter", "idm"]},
            "grid": {"fdm": ["add", "at"], "seed": [0, 1]}, "resources": {"cpu": 1, "gpu": 0.5}, "max_concurrent": 4}))
        uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
        driver = subprocess.run([str(BIN / "zoo"), "sweep", str(sweep), "--address", address, "--tracking-uri", uri],
                                cwd=tmp_path, env=base, capture_output=True, text=True, timeout=600, check=False)
        assert driver.returncode == 0, driver.stdout[-3000:] + driver.stderr[-3000:]
    finally:
        stop(head)

    client = mlflow.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=100)
    trials = [r for r in runs if r.data.tags.get("zoo.role") == "trial"]
    (pretrain,) = [r for r in runs if r.data.tags.get("zoo.role") == "pretrain"]
    assert len(trials) == 4 and all(r.info.status == "FINISHED" for r in trials + [pretrain])
    # the pretrain task holds up the 4 trials: their 4 x 0.5 GPUs, capped at one GPU
    assert pretrain.data.tags["zoo.gpu_ids"] in ("0", "1")
    ids = [r.data.tags["zoo.gpu_ids"] for r in trials]
    assert sorted(ids) == ["0", "0", "1", "1"], ids  # two trials per GPU, half a GPU each
    for run in trials + [pretrain]:
        assert run.data.tags["zoo.cuda_visible_devices"] == run.data.tags["zoo.gpu_ids"]  # what the worker saw
        assert run.data.tags["zoo.device"] == "cpu"  # trained on the CPU: the GPUs were declared, not real
        assert "util/U_1" in run.data.metrics or run is pretrain
    assert most_at_once(trials) == 4
