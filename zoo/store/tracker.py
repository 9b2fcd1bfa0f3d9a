"""What training logs into: a Tracker. MlflowTracker logs one run of the store; NullTracker logs nothing; a sweep's
trials report to Tune instead (zoo/sweep/worker.py), whose driver writes the store."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Protocol

from zoo.store.backend import init_store
from zoo.store.runs import (
    CHECKPOINT_ARTIFACT,
    Logged,
    create_run,
    log_dataset,
    log_png,
    logged_steps,
    new_metrics,
    reopen_run,
)
from zoo.store.tags import Tag
from zoo.store.uri import resolve_uri


class Tracker(Protocol):
    """What `train` logs into: MlflowTracker (zoo train), a sweep trial's TuneReporter (zoo/sweep/worker.py), the
    pretrain stage's child tracker, or NullTracker."""

    def start(self, run: Logged, run_name: str, run_id: str | None = None) -> str | None:
        """The run this training logs into: `run_id` reopened, or a new one."""

    def tag(self, key: str, value: str) -> None: ...
    def metrics(self, values: dict[str, float], step: int) -> None: ...
    def figure(self, name: str, png: bytes) -> None: ...
    def text(self, name: str, text: str) -> None: ...
    def dataset(self, name: str, digest: str, source: str) -> None: ...
    def checkpointed(self, path: Path, step: int) -> None: ...
    def finish(self, status: str = "FINISHED", message: str | None = None) -> None: ...


class NullTracker:
    """Logs nothing: training outside any store (tests, benchmarks, a library user's own loop)."""

    uri = None

    def start(self, run, run_name, run_id=None):
        return run_id

    def tag(self, key, value): pass
    def metrics(self, values, step): pass
    def figure(self, name, png): pass
    def text(self, name, text): pass
    def dataset(self, name, digest, source): pass
    def checkpointed(self, path, step): pass
    def finish(self, status="FINISHED", message=None): pass


class MlflowTracker:
    """Logs one run. Used by `zoo train`; sweeps log from the driver instead (zoo/sweep)."""

    def __init__(self, uri: str | None, experiment: str | None = None, tags: dict[str, str] | None = None):
        import mlflow

        self.uri = resolve_uri(uri)
        self.experiment_id = init_store(self.uri, experiment)
        self.client = mlflow.MlflowClient(tracking_uri=self.uri)
        self.run_id: str | None = None
        self.logged: set[tuple[str, int]] = set()
        self.tags = dict(tags or {})  # on every run this tracker creates (zoo train: its command line)

    def start(self, run: Logged, run_name: str, run_id: str | None = None, tags: dict | None = None) -> str:
        """A new run (with `tags` from its first moment), or the given one reopened (resume). Params are written
        once, on creation."""
        if run_id and not self.holds(run_id):
            run_id = None  # a run of another (or a deleted) store: this store gets a new one
        if run_id:  # resumed: the steps between its last checkpoint and the interruption are already logged
            reopen_run(self.client, run_id)
            self.run_id, self.logged = run_id, logged_steps(self.client, run_id)
            return run_id
        self.run_id = create_run(self.client, self.experiment_id, run, run_name, {**self.tags, **(tags or {})})
        return self.run_id

    def holds(self, run_id: str) -> bool:
        from mlflow.exceptions import MlflowException

        try:
            self.client.get_run(run_id)
            return True
        except MlflowException:
            return False

    def attach(self, run_id: str) -> None:
        """Log into an existing run without changing its status (zoo eval)."""
        self.run_id = run_id

    def metrics(self, values: dict[str, float], step: int) -> None:
        batch = new_metrics(values, step, self.logged, int(time.time() * 1000))
        for i in range(0, len(batch), 1000):
            self.client.log_batch(self.run_id, metrics=batch[i:i + 1000])

    def figure(self, name: str, png: bytes) -> None:
        log_png(self.client, self.run_id, name, png)

    def dataset(self, name: str, digest: str, source: str) -> None:
        log_dataset(self.client, self.run_id, name, digest, source)

    def text(self, name: str, text: str) -> None:
        self.client.log_text(self.run_id, text, name)

    def tag(self, key: str, value: str) -> None:
        self.client.set_tag(self.run_id, key, value)

    def checkpointed(self, path: Path, step: int) -> None:
        """Checkpoints stay on disk for --resume; the final one is logged as the run's `checkpoint/` artifact."""
        self.last_checkpoint = path

    def finish(self, status: str = "FINISHED", message: str | None = None) -> None:
        if status == "FINISHED" and getattr(self, "last_checkpoint", None):
            self.client.log_artifacts(self.run_id, str(self.last_checkpoint), CHECKPOINT_ARTIFACT)
        if message:
            self.client.set_tag(self.run_id, Tag.ERROR, message[:5000])
        self.client.set_terminated(self.run_id, status=status)
