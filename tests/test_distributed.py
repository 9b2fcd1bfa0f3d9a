"""The distributed path: an existing Ray cluster (head + a second node) and an MLflow tracking server."""
import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import mlflow
import pytest
import yaml

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, seconds: float = 90) -> None:
    deadline = time.time() + seconds
    while time.time() < deadline:
        try:
            urllib.request.urlopen(url, timeout=2)
            return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"{url} did not answer in {seconds}s")


@pytest.mark.slow
def test_sweep_on_a_ray_cluster_logging_to_an_mlflow_server(tmp_path):
    if shutil.which("ray", path=str(BIN)) is None or shutil.which("mlflow", path=str(BIN)) is None:
        pytest.fail("ray and mlflow CLIs must be installed in the environment")
    ray_port, mlflow_port = _free_port(), _free_port()
    # Token auth with a token of our own, so the nodes and the driver agree on a fresh machine too.
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    server = subprocess.Popen([str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(mlflow_port),
                               "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
                               "--artifacts-destination", str(tmp_path / "artifacts"), "--workers", "1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    started_ray = False
    try:
        subprocess.run([str(BIN / "ray"), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={ray_port}", "--num-cpus=1",
                        "--include-dashboard=false", "--disable-usage-stats"], check=True, env=env,
                       capture_output=True, timeout=120)
        started_ray = True
        subprocess.run([str(BIN / "ray"), "start", f"--address=127.0.0.1:{ray_port}", "--node-ip-address=127.0.0.1",
                        "--num-cpus=1"], check=True,
                       env=env, capture_output=True, timeout=120)
        _wait_http(f"http://127.0.0.1:{mlflow_port}/health")
        sweep = tmp_path / "t_dist.yaml"
        sweep.write_text(yaml.safe_dump({
            "name": "t_dist", "grid": {"fdm": ["add", "at"]},
            "base": {"preset": "act_lam", "scale": "tiny", "data": "shapes",
                     "overrides": ["eval.metrics=[util]", "train.steps=4", "train.val_every=2", "train.ckpt_every=2"]},
        }))
        uri = f"http://127.0.0.1:{mlflow_port}"
        out = subprocess.run([sys.executable, "-m", "zoo.cli", "sweep", str(sweep), "--address",
                              f"127.0.0.1:{ray_port}", "--tracking-uri", uri], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=600, check=False)
        assert out.returncode == 0, out.stderr[-3000:]
        client = mlflow.MlflowClient(uri)
        exp = client.get_experiment_by_name("lam-zoo")
        runs = client.search_runs([exp.experiment_id], "tags.`zoo.sweep` = 't_dist'")
        children = [r for r in runs if r.data.tags.get("zoo.role") == "trial"]
        assert sorted(r.info.run_name for r in children) == ["fdm=add", "fdm=at"]
        assert all(r.info.status == "FINISHED" and "util/U_1" in r.data.metrics for r in children)
    finally:
        if started_ray:
            subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env, capture_output=True, timeout=120, check=False)
        os.killpg(server.pid, 15)
        server.wait(timeout=30)
