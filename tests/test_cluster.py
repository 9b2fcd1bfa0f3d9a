"""A sweep on a two-node Ray cluster with a remote MLflow server, no state shared between the nodes, and a trial
killed once on the worker; then its model is reloaded from the server alone, from a third state root."""
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import mlflow
import pytest
import yaml

BIN = Path(sys.executable).parent
FEW = ["train.steps=6", "train.val_every=3", "train.ckpt_every=3"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(cmd, env, log: Path) -> subprocess.Popen:
    with open(log, "w") as out:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def wait_for(check, what: str, logs: list[Path], timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while not check():
        if time.time() > deadline:
            pytest.fail(f"{what} did not come up:\n" + "\n".join(p.read_text()[-2000:] for p in logs))
        time.sleep(0.5)


def server_up(url: str) -> bool:
    try:
        return urllib.request.urlopen(f"{url}/health", timeout=2).status == 200
    except OSError:
        return False


def ray_nodes(address: str, env) -> int:
    script = f"import ray; ray.init(address='{address}', logging_level='ERROR'); print(len(ray.nodes()))"
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=False)
    return int(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 and out.stdout.strip() else 0


@pytest.mark.slow
def test_sweep_on_two_nodes_and_a_server_then_eval_from_a_fresh_root(tmp_path):
    short = Path(tempfile.mkdtemp(prefix="zc", dir="/tmp"))  # Ray's socket paths must stay short
    homes = {name: tmp_path / name for name in ("head", "worker", "third")}
    for home in homes.values():
        home.mkdir()
    ray_port, mlflow_port = free_port(), free_port()
    address, url = f"127.0.0.1:{ray_port}", f"http://127.0.0.1:{mlflow_port}"
    base = {k: v for k, v in os.environ.items() if not k.startswith(("RAY_", "ZOO_", "MLFLOW_"))}
    # Token auth with a token of our own, so the nodes and the driver agree on a fresh machine too.
    base.update(RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
    logs = {name: tmp_path / f"{name}.log" for name in ("mlflow", "head", "worker")}
    server = start_server(tmp_path, mlflow_port, base, logs["mlflow"])
    try:
        check_cluster(tmp_path, short, homes, address, url, base, logs)
    finally:
        stop(server)


def start_server(tmp_path: Path, port: int, env, log: Path) -> subprocess.Popen:
    """An MLflow tracking server on its own SQLite store, serving artifacts (as a lab's server does). Without
    MLflow's GenAI job runners (huey consumers: ~30 s of CPU a server, for jobs nothing here submits), as `zoo ui`."""
    return start([str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(port),
                  "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
                  "--artifacts-destination", str(tmp_path / "server-artifacts"), "--workers", "1"],
                 {**env, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}, log)


@pytest.mark.slow
def test_an_export_imported_into_the_server_shows_its_runs_under_the_parent(tmp_path, log_sweep, capsys):
    """A sweep carried from an offline node's store to the lab's server: grouped under its parent there, the same
    table, and a second import adds nothing."""
    from zoo.cli import main as zoo
    from zoo.store.backend import init_store

    uri = f"sqlite:///{tmp_path / 'node.db'}"
    init_store(uri)
    trials = {f"fdm={f} seed={s}": {"util/U_8": 1.0 + s + (f == "at")} for f in ("add", "at") for s in (0, 1)}
    _, parent, ids = log_sweep(uri, "t_carried", trials, {"metrics": ["util/U@8"]})
    assert zoo(["export", parent, "--tracking-uri", uri, "--out", str(tmp_path / "export")]) == 0
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = start_server(tmp_path, port, {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_")},
                          tmp_path / "mlflow.log")
    try:
        wait_for(lambda: server_up(url), "the MLflow server", [tmp_path / "mlflow.log"])
        assert zoo(["import", str(tmp_path / "export"), "--tracking-uri", url]) == 0
        assert zoo(["import", str(tmp_path / "export"), "--tracking-uri", url]) == 0
        out = capsys.readouterr().out
        assert "imported sweep t_carried" in out and "nothing imported" in out
        client = mlflow.MlflowClient(url)
        runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=100)
        [new_parent] = [r for r in runs if r.data.tags.get("zoo.role") == "parent"]
        children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == new_parent.info.run_id]
        assert len(runs) == 1 + len(ids) and sorted(r.info.run_name for r in children) == sorted(ids)
        assert new_parent.data.tags["zoo.source_run_id"] == parent
        tables = []
        for store in (uri, url):
            assert zoo(["table", "t_carried", "--tracking-uri", store]) == 0
            tables.append(capsys.readouterr().out)
        assert tables[0] == tables[1]
    finally:
        stop(server)


def stop(proc: subprocess.Popen) -> None:
    """SIGTERM to the process group (Ray's and MLflow's children too), then SIGKILL."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def check_cluster(tmp_path, short, homes, address, url, base, logs):
    procs = []
    try:
        procs.append(start([str(BIN / "ray"), "start", "--head", "--block", f"--port={address.rsplit(':', 1)[1]}",
                            "--node-ip-address=127.0.0.1", "--num-cpus=0", "--include-dashboard=false",
                            f"--temp-dir={short}"], {**base, "ZOO_HOME": str(homes["head"])}, logs["head"]))
        wait_for(lambda: ray_nodes(address, base) >= 1, "the Ray head", [logs["head"]])
        # The worker node: its own state root, and the fault that kills the first trial reaching a checkpoint on it.
        procs.append(start([str(BIN / "ray"), "start", "--block", f"--address={address}",
                            "--node-ip-address=127.0.0.2", "--num-cpus=2"],
                           {**base, "ZOO_HOME": str(homes["worker"]), "ZOO_FAULT": "trial_after_checkpoint"},
                           logs["worker"]))
        wait_for(lambda: ray_nodes(address, base) >= 2, "the Ray worker node", [logs["worker"]])
        wait_for(lambda: server_up(url), "the MLflow server", [logs["mlflow"]])

        sweep = tmp_path / "t_cluster.yaml"
        sweep.write_text(yaml.safe_dump({
            "name": "t_cluster",
            "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[probe]", *FEW]},
            # the head node has no CPUs for work (as a GPU cluster's head often has none): all runs go to the worker
            "pretrain": {"overrides": ["eval.metrics=[probe]", *FEW], "freeze": ["adapter", "idm"]},
            "grid": {"fdm": ["add", "at"], "seed": [0, 1]}, "max_concurrent": 2, "max_failures": 1}))
        started = time.time()
        driver = subprocess.run([str(BIN / "zoo"), "sweep", str(sweep), "--tracking-uri", url,
                                 "--storage-path", str(tmp_path / "shared-storage")],  # no --address: RAY_ADDRESS
                                cwd=homes["head"], env={**base, "ZOO_HOME": str(homes["head"]), "RAY_ADDRESS": address},
                                capture_output=True, text=True, timeout=900, check=False)
        wall = time.time() - started
        assert driver.returncode == 0, driver.stdout[-3000:] + driver.stderr[-3000:]
    finally:
        for proc in reversed(procs):  # everything this test started, by process group
            stop(proc)

    assert (homes["worker"] / ".cache" / "faults" / "trial_after_checkpoint").exists(), driver.stdout[-3000:]
    # Nothing of the cluster is left on this machine's disks: the model must come from the server.
    shutil.rmtree(short, ignore_errors=True)
    shutil.rmtree(homes["worker"])
    shutil.rmtree(tmp_path / "shared-storage")

    client = mlflow.MlflowClient(url)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=100)
    by_role = {}
    for run in runs:
        by_role.setdefault(run.data.tags.get("zoo.role"), []).append(run)
    assert sorted((k, len(v)) for k, v in by_role.items()) == [("parent", 1), ("pretrain", 1), ("trial", 4)]
    where = {r.info.run_name: r.data.tags.get("zoo.node_ip") for r in by_role["pretrain"] + by_role["trial"]}
    assert set(where.values()) == {"127.0.0.2"}, where
    for run in by_role["pretrain"] + by_role["trial"]:
        assert run.info.status == "FINISHED" and "zoo.error" not in run.data.tags, run.info.run_name
        assert client.list_artifacts(run.info.run_id, "checkpoint"), run.info.run_name
        for key in run.data.metrics:
            steps = [m.step for m in client.get_metric_history(run.info.run_id, key)]
            assert len(steps) == len(set(steps)), f"{run.info.run_name}: {key} logged twice at a step"

    # A third state root with only the server's URI reloads a worker trial and measures the same probe.
    trial = next(r for r in by_role["trial"] if r.data.tags.get("zoo.node_ip") == "127.0.0.2")
    evaluated = subprocess.run([str(BIN / "zoo"), "eval", f"runs:/{trial.info.run_id}", "--metrics", "probe",
                                "--tracking-uri", url], cwd=homes["third"],
                               env={**base, "ZOO_HOME": str(homes["third"])}, capture_output=True, text=True,
                               timeout=300, check=False)
    assert evaluated.returncode == 0, evaluated.stdout[-2000:] + evaluated.stderr[-3000:]
    history = sorted(m.value for m in client.get_metric_history(trial.info.run_id, "probe/mse"))
    assert len(history) == 2 and abs(history[0] - history[1]) < 1e-6, history
    assert (homes["third"] / ".cache" / "downloads" / trial.info.run_id).is_dir()
    print(json.dumps({"wall_s": round(wall), "runs": where}))
