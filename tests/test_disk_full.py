"""A full disk: one line naming the disk and the folder (exit 2), the traceback in a log it names, nothing
half-written, the store readable; after space is freed, --resume finishes every trial with no step logged twice."""
import errno
import json
import os
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from zoo import checkpoint
from zoo.diskfull import full_disk, message
from zoo.faults import ENOSPC, WRITE_POINT

ROOT = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^zoo: error: no space left on (\S+) \(the disk at \S+(?:, \d+ MiB free)?\): free space and "
                  r"(run with --resume|run it again); details in (\S+)$")


def _sqlite_full():
    import sqlalchemy.exc
    from mlflow.exceptions import MlflowException

    try:
        try:
            raise sqlalchemy.exc.OperationalError("INSERT ...", {}, sqlite3.OperationalError("database or disk is full"))
        except sqlalchemy.exc.OperationalError as err:
            raise MlflowException(message=err) from err
    except MlflowException as err:
        return err


@pytest.mark.parametrize("make,named", [
    (lambda: OSError(errno.ENOSPC, "No space left on device", "/x/ckpt/model.safetensors"), "/x/ckpt/model.safetensors"),
    (lambda: OSError(errno.EDQUOT, "Disk quota exceeded"), None),
    (lambda: OSError(errno.ENOSPC, "No space left on device", "/tmp/a", None, "/h/mlruns/a"), "/h/mlruns/a"),
    (lambda: RuntimeError("OSError: [Errno 28] No space left on device: '/tmp/a' -> '/h/mlruns/a'"), "/h/mlruns/a"),
    (_sqlite_full, None),
    (lambda: RuntimeError("ray::trial_fn() failed\nOSError: [Errno 28] No space left on device: '/h/.cache/ray/x'"),
     "/h/.cache/ray/x"),
], ids=["oserror", "quota", "copy", "copy-text", "sqlite-in-mlflow", "ray-task-text"])
def test_every_writer_s_full_disk_is_recognised(make, named):
    assert full_disk(make()) == (True, named)


def test_other_errors_are_not_a_full_disk():
    assert full_disk(OSError(errno.EACCES, "Permission denied", "/x")) == (False, None)
    assert full_disk(ValueError("disk")) == (False, None)


def test_the_line_names_the_folder_and_its_disk_and_the_log_holds_the_traceback(tmp_path, monkeypatch):
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    (tmp_path / "mlruns").mkdir()
    try:
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "mlruns" / "mlflow.db"))
    except OSError as err:
        line = message(err, "sweep", tmp_path, resumable=True)
    found = LINE.match(f"zoo: error: {line}")
    assert found and found.group(1) == str(tmp_path / "mlruns") and found.group(2) == "run with --resume", line
    assert "Traceback" in Path(found.group(3)).read_text()


def _sweep_file(folder: Path) -> Path:
    path = folder / "t_full.yaml"
    path.write_text(yaml.safe_dump({
        "name": "t_full", "base": {"preset": "act_lam", "scale": "tiny", "overrides": [
            "eval.metrics=[util]", "train.steps=6", "train.val_every=3", "train.ckpt_every=3"]},
        "grid": {"seed": [0, 1]}, "max_concurrent": 2}))
    return path


def _sweep(home: Path, *extra, fault=None):
    env = {k: v for k, v in os.environ.items() if k not in ("ZOO_FAULT", "MLFLOW_TRACKING_URI", "RAY_ADDRESS")}
    env.update({"ZOO_HOME": str(home), "PYTHONPATH": str(ROOT), **({"ZOO_FAULT": fault} if fault else {})})
    return subprocess.run([sys.executable, "-m", "zoo.cli", "sweep", str(_sweep_file(home)), *extra], cwd=home,
                          env=env, capture_output=True, text=True, timeout=420, check=False)


def _one_line(done, again: str = "run with --resume") -> Path:
    """The failed sweep: exit 2, no traceback, its last line the disk's, with what to run next; -> the folder."""
    shown = done.stdout + done.stderr
    assert done.returncode == 2, shown[-4000:]
    assert "Traceback" not in shown, shown[-4000:]
    last = done.stderr.strip().splitlines()[-1]
    found = LINE.match(last)
    assert found and found.group(2) == again, last
    assert re.search(r"No space left on device|database or disk is full", Path(found.group(3)).read_text())
    return Path(found.group(1))


def _resumed_whole(home: Path, *again: str) -> None:
    """The command the line named (space freed) finishes every trial, logs no step twice, leaves no run RUNNING, and
    the store reads."""
    done = _sweep(home, *again)
    assert done.returncode == 0, (done.stdout + done.stderr)[-4000:]
    db = home / "mlruns" / "mlflow.db"
    assert sqlite3.connect(db).execute("PRAGMA integrity_check").fetchone() == ("ok",)
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{db}")
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()])
    assert sorted(r.data.tags.get("zoo.role") for r in runs) == ["parent", "trial", "trial"]
    for run in runs:
        assert run.info.status == "FINISHED" and "zoo.error" not in run.data.tags, (run.info.run_name, run.data.tags)
        for key in run.data.metrics:
            steps = [m.step for m in client.get_metric_history(run.info.run_id, key)]
            assert len(steps) == len(set(steps)), f"{run.info.run_name}: {key} logged twice at a step"
        if run.data.tags.get("zoo.role") == "trial":  # its checkpoint artifact (what a copy on a full disk cut) is whole
            got = client.download_artifacts(run.info.run_id, "checkpoint", str(home / f"dl-{run.info.run_id}"))
            assert checkpoint.broken(Path(got)) is None, run.info.run_name
    # Tune's torn result.json was trimmed: no trial's metrics fail to parse. A trial the full disk stopped before Tune
    # wrote any result file is only named by Tune ("were not found"), and its run finished above.
    torn = [line for line in done.stderr.splitlines() if "Could not fetch metrics" in line and "not found" not in line]
    assert not torn, done.stderr[-2000:]


def _nothing_half_written(home: Path) -> None:
    """What zoo reads back is whole: its checkpoints, pointers, owners, caches and sweep state. Tune's copies of the
    trial folders (under .cache/ray) are Tune's writes, which zoo never reads; of them, a resumed trial loads only
    Tune's checkpoint, and only when it is whole (zoo/sweep/worker.py)."""
    cache, tune_copies = home / ".cache", home / ".cache" / "ray"
    ours = lambda paths: [p for p in paths if not p.is_relative_to(tune_copies)]
    for step in ours(cache.rglob("step-*")):
        assert checkpoint.broken(step) is None, step
    for pointer in ours(cache.rglob("latest")):
        assert checkpoint.broken(pointer.parent / pointer.read_text()) is None, pointer
    for path in [*ours(cache.rglob("owner.json")), *tune_copies.glob("t_full-*.json"), *cache.glob("features/*.json"),
                 *cache.glob("data/**/manifest.json")]:
        json.loads(path.read_text())
    for npy in (cache / "features").glob("*.npy"):
        np.load(npy, mmap_mode="r")


@pytest.mark.slow
@pytest.mark.parametrize("point,resumes", [("metric_batch", True), ("checkpoint_before_latest", True),
                                           (WRITE_POINT, False)])
def test_an_injected_full_disk_is_one_line_then_resume_finishes(point, resumes, tmp_path):
    """The MLflow store (the driver's metric batch), a trial's checkpoint, and every atomic write, in turn (the
    first of which, the sweep's state file, comes before anything ran: the line says to run it again, and the
    parent run it had made is gone)."""
    _one_line(_sweep(tmp_path, fault=f"{point}:{ENOSPC}"), "run with --resume" if resumes else "run it again")
    _nothing_half_written(tmp_path)
    _resumed_whole(tmp_path, *(["--resume"] if resumes else []))
    _nothing_half_written(tmp_path)


@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs as ZOO_HOME (a tiny sweep writes about 5); skipped where this process may not mount."""
    home = tmp_path / "home"
    home.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(home)], capture_output=True,
                             text=True, check=False)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.strip() or mounted.returncode}): run as root")
    try:
        yield home
    finally:
        subprocess.run(["umount", "-l", str(home)], check=False)


@pytest.mark.slow
def test_a_sweep_on_a_small_disk_is_one_line_then_resume_finishes(small_disk):
    folder = _one_line(_sweep(small_disk))
    assert folder.is_relative_to(small_disk), folder
    _nothing_half_written(small_disk)
    subprocess.run(["mount", "-o", "remount,size=64m", str(small_disk)], check=True)  # space freed
    _resumed_whole(small_disk, "--resume")
    _nothing_half_written(small_disk)
