"""The trial side of a sweep: the function Tune runs in a worker, and the reporter that hands what `train` logs to
Tune (the driver writes MLflow)."""
from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

from zoo import cache_dir, checkpoint
from zoo.config import load_config
from zoo.faults import fault
from zoo.store.tags import Tag
from zoo.sweep.spec import trial_overrides


class TuneReporter:
    """The trial side of tracking: buffers what `train` logs and hands it to Tune; the driver writes MLflow."""

    def __init__(self):
        self.history: list[tuple[dict, int, int]] = []  # (values, step, ms since the epoch when measured)
        self.latest: dict[str, float] = {}  # carried across reports: schedulers read their metric from every one
        self.figures: dict[str, bytes] = {}
        self.texts: dict[str, str] = {}
        self.tags: dict[str, str] = {Tag.NODE_IP: node_ip(), **gpu_tags()}

    def start(self, run, run_name, run_id=None):
        return run_id

    def tag(self, key: str, value: str) -> None:
        self.tags[key] = value

    def metrics(self, values: dict, step: int) -> None:
        self.history.append((dict(values), step, int(time.time() * 1000)))
        if any(k.startswith("val/") for k in values):
            self._report(step)  # at every validation: live curves in the UI, and what schedulers compare

    def figure(self, name: str, png: bytes) -> None:
        self.figures[name] = png

    def text(self, name: str, text: str) -> None:
        self.texts[name] = text

    def dataset(self, name: str, digest: str, source: str) -> None:
        self.tags[Tag.DATASET] = json.dumps({"name": name, "digest": digest, "source": source})

    def checkpointed(self, path: Path, step: int) -> None:
        from ray import tune

        self._report(step, checkpoint=tune.Checkpoint.from_directory(str(path)))
        fault("trial_after_checkpoint")

    def finish(self, status: str = "FINISHED", message: str | None = None) -> None:
        if status == "FINISHED":
            self._report(None, done=True)

    def _report(self, step, checkpoint=None, done=False):
        from ray import tune

        for values, *_ in self.history:
            self.latest.update(values)
        result = {**self.latest, "zoo_step": step if step is not None else (self.history[-1][1] if self.history else 0),
                  "zoo_history": json.dumps(self.history), "zoo_done": done, "zoo_tags": dict(self.tags)}
        if done:
            result["zoo_figures"] = {k: v.hex() for k, v in self.figures.items()}
            result["zoo_texts"] = dict(self.texts)
        self.history = []
        tune.report(result, checkpoint=checkpoint)


def node_ip() -> str:
    """The address of the Ray node this worker runs on (tagged on each run: where it trained). Not
    ray.util.get_node_ip_address(): in a worker that is the host's outward address, whatever --node-ip-address says."""
    import ray

    node = ray.get_runtime_context().get_node_id()
    return next((n["NodeManagerAddress"] for n in ray.nodes() if n["NodeID"] == node), ray.util.get_node_ip_address())


def gpu_tags() -> dict[str, str]:
    """The GPUs Ray gave this worker, as run tags: Ray's ids and the CUDA_VISIBLE_DEVICES it set (none on CPU)."""
    import ray

    ids = ray.get_gpu_ids()
    if not ids:
        return {}
    return {Tag.GPU_IDS: ",".join(str(i) for i in ids), Tag.CUDA_VISIBLE_DEVICES:
            os.environ.get("CUDA_VISIBLE_DEVICES", "")}


def worker_device(requested: str) -> str:
    """The device a worker trains on. ZOO_FAKE_GPUS=1 on a node (tests: a cluster that declares GPUs it does not
    have) trains on the CPU what Ray scheduled on a GPU share, so the scheduling is exercised without a GPU."""
    import torch

    if requested == "cuda" and os.environ.get("ZOO_FAKE_GPUS") == "1" and not torch.cuda.is_available():
        return "cpu"
    return requested


def trial_fn(config: dict) -> None:
    """One Tune trial: compose its config, resume from Tune's last checkpoint if any, train, report."""
    import torch
    from ray import tune

    from zoo.train import train

    torch.set_num_threads(max(1, int(config["threads"])))
    # The node's own state folder when it set one (`ZOO_HOME` in the worker's environment), else the driver's: Tune
    # runs trials in their own folders, where the default (the working directory's project) would be wrong.
    os.environ.setdefault("ZOO_HOME", config["home"])
    os.environ.setdefault("ZOO_PROJECT", config.get("project", config["home"]))  # its plugins, conf/ and sweeps/
    overrides = trial_overrides(config)
    # Its checkpoints in the node's state folder, not in Tune's trial folder (a temporary Ray session folder), so the
    # run's zoo.run_dir tag names a folder that outlives the session; the trial id keeps it across --resume
    context = tune.get_context()
    run_dir = cache_dir("trials", context.get_experiment_name(), context.get_trial_id())
    run = load_config(overrides + [f"train.run_dir='{run_dir}'",
                                   f"device={worker_device(config['device'])}",
                                   f"train.threads={max(1, int(config['threads']))}"])  # Tune's CPUs for this trial
    ckpt = tune.get_checkpoint()
    with ckpt.as_directory() if ckpt else contextlib.nullcontext(None) as restored:
        # Tune's checkpoint when it has one, whole (Tune copies it without a rename: a full disk can cut it); else our
        # own in the trial dir (Tune may not have recorded the newest before the driver died).
        whole = restored and checkpoint.broken(Path(restored)) is None
        train(run, TuneReporter(), resume=Path(restored) if whole else True, progress=False)
