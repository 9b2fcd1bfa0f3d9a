"""Kill and resume at every named fault point (ZOO_FAULT), Ctrl-C, and checkpoints that never lose work."""
import os
import signal
import subprocess
import sys
import time

import mlflow
import pytest
import torch
import yaml

from zoo import checkpoint
from zoo.checkpoint import CheckpointError
from zoo.faults import DRIVER_POINTS, WORKER_POINTS
from zoo.stopping import sigterm_as_ctrl_c


def _history_ok(client, run) -> None:
    """Every run FINISHED, no stale error, and no (metric, step) logged twice in its full history."""
    assert run.info.status == "FINISHED", (run.info.run_name, run.info.status)
    assert "zoo.error" not in run.data.tags, run.data.tags["zoo.error"]
    for key in run.data.metrics:
        steps = [m.step for m in client.get_metric_history(run.info.run_id, key)]
        assert len(steps) == len(set(steps)), f"{run.info.run_name}: {key} logged twice at a step"


def _all_runs(uri):
    client = mlflow.MlflowClient(uri)
    return client, client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=1000)


FEW = ["train.steps=6", "train.val_every=3", "train.ckpt_every=3"]


def _fault_sweep(tmp_path, max_failures: int = 1):
    """A pretrain and 4 trials, two at a time, at the tiny scale: -> (the `zoo sweep` command, its env, the store)."""
    sweep = tmp_path / "t_fault.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "t_fault", "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[util]", *FEW]},
        "pretrain": {"overrides": ["eval.metrics=[probe]", *FEW], "freeze": ["adapter", "idm"]},
        "grid": {"fdm": ["add", "at"], "seed": [0, 1]}, "max_concurrent": 2, "max_failures": max_failures}))
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cmd = [sys.executable, "-m", "zoo.cli", "sweep", str(sweep), "--tracking-uri", uri]
    return cmd, {**os.environ, "ZOO_HOME": str(tmp_path)}, uri


def _run_with_faults(cmd, env, tmp_path, points: list[str]) -> int:
    """Run the sweep with `points` armed; -> its exit code, once each point has been reached."""
    with open(tmp_path / "run.log", "w") as log:
        driver = subprocess.Popen(cmd, cwd=tmp_path, env={**env, "ZOO_FAULT": ",".join(points)},
                                  start_new_session=True, stdout=log, stderr=subprocess.STDOUT)
    try:
        code = driver.wait(timeout=300)
    finally:
        try:
            os.killpg(driver.pid, signal.SIGKILL)  # whatever the dead driver left running (Ray's processes)
        except ProcessLookupError:
            pass
    log = (tmp_path / "run.log").read_text()[-3000:]
    for point in points:
        assert (tmp_path / ".cache" / "faults" / point).exists(), f"{point} was not reached:\n{log}"
    return code


def _whole(uri) -> None:
    """The sweep's runs are all there, finished, each step logged once."""
    client, runs = _all_runs(uri)
    roles = sorted(r.data.tags.get("zoo.role") for r in runs)
    assert roles == ["parent", "pretrain", "trial", "trial", "trial", "trial"], roles
    for run in runs:
        _history_ok(client, run)


@pytest.mark.slow
def test_killed_workers_at_every_worker_fault_point_are_retried_and_the_sweep_finishes(tmp_path):
    """One sweep loses a worker at each worker point (the pretrain task and trials): Ray retries the task, Tune the
    trial from its last checkpoint, and every run ends whole. max_failures 2: one process can die at two points."""
    cmd, env, uri = _fault_sweep(tmp_path, max_failures=2)
    assert _run_with_faults(cmd, env, tmp_path, list(WORKER_POINTS)) == 0, (tmp_path / "run.log").read_text()[-3000:]
    _whole(uri)


@pytest.mark.slow
def test_a_driver_killed_at_each_driver_fault_point_then_resumed_loses_and_doubles_nothing(tmp_path):
    """The driver is killed at one point, resumed, killed at the next in the resumed session, and so on; before the
    last `--resume` the kill also cuts Tune's state file in the sweep folder (Tune copies it there without a rename,
    as a full disk can too), and --resume puts back its last whole copy (zoo/sweep/tune_state.py)."""
    cmd, env, uri = _fault_sweep(tmp_path)
    for i, point in enumerate(DRIVER_POINTS):
        if i == 0:
            code = _run_with_faults(cmd, env, tmp_path, [point])
        else:
            code = _run_with_faults(cmd + ["--resume"], env, tmp_path, [point])
        assert code == -signal.SIGKILL, (point, (tmp_path / "run.log").read_text()[-3000:])
    state = max((tmp_path / ".cache" / "ray").glob("t_fault-*/experiment_state-*.json"))
    state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    resumed = subprocess.run(cmd + ["--resume"], cwd=tmp_path, env=env, capture_output=True, text=True,
                             timeout=300, check=False)
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-3000:]
    _whole(uri)


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_then_resume_is_one_run_each_step_once(tmp_path, stop):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    # 100 steps: interrupted at step 40 with more than half the run still ahead (6 s or more of it; the test polls
    # every 0.2 s), resumed within its timeout on a busy machine
    cmd = [sys.executable, "-m", "zoo.cli", "train", "scale=tiny", "train.steps=100", "train.val_every=20",
           "train.ckpt_every=20", "eval.metrics=[util]", "--tracking-uri", uri]
    env = {**os.environ, "ZOO_HOME": str(tmp_path)}
    # The child must see SIGINT as a terminal's Ctrl-C delivers it, even when this test runs in the background,
    # which ignores SIGINT: a handled signal is reset to its default at exec, an ignored one stays ignored.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    deadline = time.time() + 120
    while not list((tmp_path / ".cache" / "runs").glob("*/step-0000040")):
        assert time.time() < deadline and proc.poll() is None, "no checkpoint in time"
        time.sleep(0.2)
    proc.send_signal(stop)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("zoo: interrupted (train); --resume")
    client, runs = _all_runs(uri)
    assert len(runs) == 1 and runs[0].info.status == "KILLED"
    assert runs[0].data.tags["zoo.error"].startswith("interrupted at step")
    again = subprocess.run(cmd + ["--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
                           check=False)
    assert again.returncode == 0, again.stderr[-3000:]
    client, runs = _all_runs(uri)
    assert len(runs) == 1
    _history_ok(client, runs[0])
    assert len(client.get_metric_history(runs[0].info.run_id, "train/loss")) == 10  # every 10th of 100 steps, once


@pytest.mark.slow
@pytest.mark.parametrize("stop", ["ctrl-c to its process group", "sigterm to the driver"])
def test_ctrl_c_of_a_sweep_is_killed_with_the_resume_command_then_resume_finishes_it(tmp_path, stop):
    sweep = tmp_path / "t_int.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "t_int", "base": {"preset": "act_lam", "scale": "tiny", "overrides": [
            # 100 steps: a trial's first report (step 20) comes 80 steps (8 s or more) before its end, and the test
            # polls every second, so the signal lands with trials running
            "eval.metrics=[util]", "train.steps=100", "train.val_every=20", "train.ckpt_every=20"]},
        "grid": {"seed": [0, 1, 2]}, "max_concurrent": 2}))
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cmd = [sys.executable, "-m", "zoo.cli", "sweep", str(sweep), "--tracking-uri", uri]
    env = {**os.environ, "ZOO_HOME": str(tmp_path)}
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # see the train test above
    try:  # its own process group, which Ctrl-C in a terminal signals as a whole (Ray's processes too)
        driver = subprocess.Popen(cmd, cwd=tmp_path, env=env, start_new_session=True, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        deadline = time.time() + 180
        while True:  # until a trial has logged its first losses
            assert time.time() < deadline and driver.poll() is None, "no trial logged in time"
            if (tmp_path / "mlflow.db").exists() and any(
                    "train/loss" in r.data.metrics for r in _all_runs(uri)[1]):
                break
            time.sleep(1)
        if stop == "sigterm to the driver":  # `kill PID` or a scheduler's stop: ray.init's handler would just exit
            driver.send_signal(signal.SIGTERM)
        else:
            os.killpg(driver.pid, signal.SIGINT)
        _, err = driver.communicate(timeout=120)
    finally:
        try:
            os.killpg(driver.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert driver.returncode == 130, err[-3000:]
    assert err.strip().splitlines()[-1].startswith("zoo: interrupted (sweep); --resume"), err[-3000:]
    client, runs = _all_runs(uri)
    parent = next(r for r in runs if r.data.tags.get("zoo.role") == "parent")
    assert parent.info.status == "KILLED"
    assert "zoo sweep t_int --resume" in parent.data.tags["zoo.error"]
    assert not [r for r in runs if r.info.status == "RUNNING"], [r.info.run_name for r in runs]
    again = subprocess.run(cmd + ["--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
                           check=False)
    assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-3000:]
    client, runs = _all_runs(uri)
    assert sorted(r.data.tags.get("zoo.role") for r in runs) == ["parent", "trial", "trial", "trial"]
    assert len(client.get_metric_history(parent.info.run_id, "sweep/session_min")) == 2  # its time, not its pause
    for run in runs:
        _history_ok(client, run)


def test_sigterm_takes_the_ctrl_c_path_even_where_sigint_is_ignored():
    called = []
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        sigterm_as_ctrl_c()
        signal.signal(signal.SIGINT, lambda signum, frame: called.append(signum))  # e.g. Tune's, while a sweep runs
        signal.raise_signal(signal.SIGTERM)
        assert called == [signal.SIGINT]
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a background job's
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])


# ---------------------------------------------------------------- checkpoints


def _save(run_dir, step, model, opt):
    return checkpoint.save(run_dir, model, opt, step, {"run_id": f"run-{step}", "config": {}}, keep=2)


@pytest.fixture
def model_opt():
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.AdamW(model.parameters())
    model(torch.ones(1, 3)).sum().backward()
    opt.step()
    return model, opt


@pytest.mark.parametrize("damage", ["state.json missing", "optim truncated", "model truncated", "latest dangling"])
def test_resume_takes_the_newest_checkpoint_that_loads_in_full(tmp_path, model_opt, damage, caplog):
    model, opt = model_opt
    _save(tmp_path, 10, model, opt)
    newest = _save(tmp_path, 20, model, opt)
    if damage == "state.json missing":
        (newest / "state.json").unlink()
    elif damage == "latest dangling":
        (tmp_path / "latest").write_text("step-0000030")
    else:
        file = newest / ("optim.safetensors" if damage.startswith("optim") else "model.safetensors")
        file.write_bytes(file.read_bytes()[:-4])
    expected = newest if damage == "latest dangling" else tmp_path / "step-0000010"
    found = checkpoint.latest(tmp_path)
    assert found == expected
    assert checkpoint.load(found, model, opt)["step"] == int(expected.name[5:])
    if expected != newest:
        assert any("step-0000020 skipped" in r.getMessage() for r in caplog.records)
        # saving again never deletes the intact step 10 while step 20 is broken
        checkpoint.prune(tmp_path, keep=2)
        assert (tmp_path / "step-0000010").is_dir()


def test_no_intact_checkpoint_is_an_error_not_a_fresh_start(tmp_path, model_opt):
    model, opt = model_opt
    newest = _save(tmp_path, 10, model, opt)
    (newest / "model.safetensors").unlink()
    with pytest.raises(CheckpointError, match="no checkpoint loads in full.*model.safetensors is missing"):
        checkpoint.latest(tmp_path)


def test_a_truncated_optimizer_file_is_one_line(tmp_path, model_opt):
    model, opt = model_opt
    newest = _save(tmp_path, 10, model, opt)
    (newest / "optim.safetensors").write_bytes(b"\x00" * 5)
    with pytest.raises(CheckpointError, match="optim.safetensors: corrupt or missing optimizer state") as err:
        checkpoint.load(newest, model, opt)
    assert "\n" not in str(err.value)


def test_a_run_dir_has_one_training_process(tmp_path):
    held = checkpoint.lock(tmp_path)
    try:
        with pytest.raises(CheckpointError, match=f"in use by another training process \\(PID {os.getpid()}\\)"):
            checkpoint.lock(tmp_path)
    finally:
        held.release()
    checkpoint.lock(tmp_path).release()  # free again


def test_the_run_id_is_stored_when_the_run_is_created(tmp_path, tiny):
    from zoo.train import train

    class Tracker:
        uri = None  # a tracker without a store

        def start(self, cfg, name, run_id=None):
            return run_id or "run-abc"

        def __getattr__(self, name):
            return lambda *a, **k: None

    cfg = tiny("train.steps=2", "eval.metrics=[]", f"train.run_dir={tmp_path}")
    train(cfg, Tracker(), progress=False)
    assert checkpoint.owner(tmp_path) == {"run_id": "run-abc", "store": None}


def test_a_new_store_appears_whole_or_not_at_all(tmp_path):
    from zoo.store.backend import init_store

    db = tmp_path / "mlruns" / "mlflow.db"
    db.parent.mkdir()
    (db.parent / ".mlflow.db.creating").write_bytes(b"a creator killed half-way")  # its leftover is replaced
    assert init_store(f"sqlite:///{db}") == init_store(f"sqlite:///{db}")
    assert db.is_file() and not (db.parent / ".mlflow.db.creating").exists()
