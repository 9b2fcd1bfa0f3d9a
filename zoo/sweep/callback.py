"""The driver's MLflow logging for a sweep: the only process that writes the store, so SQLite never races.

Child runs are found by their `zoo.trial_id` tag before one is created, so a resumed sweep reopens the same runs.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from mlflow.entities import RunTag
from ray.tune import Callback

from zoo.config import load_config
from zoo.diskfull import FULL_TEXT
from zoo.faults import fault
from zoo.metrics import higher_is_better
from zoo.store.keys import metric_key
from zoo.store.names import trial_params
from zoo.store.runs import (
    CHECKPOINT_ARTIFACT,
    create_run,
    log_dataset,
    log_png,
    logged_steps,
    new_metrics,
    reopen_run,
)
from zoo.store.tags import Role, Tag, tag_filter
from zoo.sweep.spec import trial_count, trial_overrides
from zoo.train import run_key


class MlflowSweepCallback(Callback):
    def __init__(self, uri: str, experiment_id: str, parent_id: str, spec, name_of):
        self.uri, self.experiment_id, self.parent_id = uri, experiment_id, parent_id
        self.spec, self.name_of = spec, name_of
        self._client = None
        self.runs: dict[str, str] = {}  # tune trial id -> MLflow run id
        self.logged: dict[str, set] = {}  # run id -> (metric key, step) already in the store
        self.tagged: dict[str, dict] = {}  # run id -> the trial's tags already in the store
        self.started = time.time()
        self.best: tuple[float, str] | None = None
        self.shown = None
        self.ended_before: int | None = None
        self.total = trial_count(spec)

    def setup(self, **info):
        self.started = time.time()  # also on resume, where Tune restores this callback from its pickle
        self.ended_before = None  # trials a resumed sweep found ended: the ETA counts this session's pace only
        self.runs, self.logged, self.tagged = {}, {}, {}  # a pickle may predate the last points logged: re-read them from the store
        self.best = self._stored_best()  # Tune's pickle is the callback at the start: a resume reads the best back

    def _stored_best(self) -> tuple[float, str] | None:
        """The parent's best so far, as _tag_best wrote it: a resumed sweep compares its trials with it."""
        metric = self._best_metric()
        if metric is None:
            return None
        parent = self.client.get_run(self.parent_id).data
        value, trial = parent.metrics.get(f"best/{metric_key(metric)}"), parent.tags.get(Tag.BEST_TRIAL)
        return (value, trial) if value is not None and trial else None

    def __getstate__(self):  # Tune pickles its run config; the client is rebuilt on demand
        return {**self.__dict__, "_client": None}

    @property
    def client(self):
        if self._client is None:
            import mlflow

            self._client = mlflow.MlflowClient(tracking_uri=self.uri)
        return self._client

    def _child(self, trial) -> str:
        if trial.trial_id in self.runs:
            return self.runs[trial.trial_id]
        found = self.client.search_runs(
            [self.experiment_id],
            tag_filter({Tag.TRIAL_ID: trial.trial_id, Tag.PARENT: self.parent_id}),
            max_results=1)
        if found:  # a resumed trial: the same run, and no (metric, step) logged twice
            run_id = found[0].info.run_id
            reopen_run(self.client, run_id)
            self.logged[run_id] = logged_steps(self.client, run_id)
        else:
            run = load_config(trial_overrides(trial.config))
            name = self.name_of(trial.config)
            point = {f"{Tag.GRID}.{k}": v for k, v in trial_params(name).items() if k != "seed" and "trial" in trial.config}
            run_id = create_run(self.client, self.experiment_id, run, name, {
                Tag.PARENT: self.parent_id, Tag.SWEEP: self.spec.name, Tag.TRIAL_ID: trial.trial_id,
                Tag.CONFIG_HASH: run_key(run), "seed": str(run.seed), Tag.ROLE: Role.TRIAL.value, **point})
            self.logged[run_id] = set()
        self.runs[trial.trial_id] = run_id
        return run_id

    def on_trial_start(self, iteration, trials, trial, **info):
        self._child(trial)

    def on_trial_result(self, iteration, trials, trial, result, **info):
        run_id = self._child(trial)
        now = int(time.time() * 1000)
        logged = self.logged.setdefault(run_id, set())
        # each point with the time the trial measured it (older reporters sent none: the time it arrived)
        metrics = [m for values, step, *when in json.loads(result.get("zoo_history", "[]"))
                   for m in new_metrics(values, step, logged, when[0] if when else now)]
        for i in range(0, len(metrics), 1000):
            self.client.log_batch(run_id, metrics=metrics[i:i + 1000])
            fault("metric_batch")
        # a report carries every tag the trial set so far: write only the new ones, in one transaction
        tagged = self.tagged.setdefault(run_id, {})
        new = {k: str(v) for k, v in result.get("zoo_tags", {}).items() if tagged.get(k) != str(v)}
        if Tag.DATASET in new:  # the trial's data, as an MLflow dataset input
            log_dataset(self.client, run_id, **json.loads(new[Tag.DATASET]))
        if new:
            self.client.log_batch(run_id, tags=[RunTag(k, v) for k, v in new.items()])
            tagged.update(new)
        if result.get("zoo_done"):
            self._log_checkpoint(run_id, trial)
            for name, hexed in result.get("zoo_figures", {}).items():
                log_png(self.client, run_id, name, bytes.fromhex(hexed))
            for name, text in result.get("zoo_texts", {}).items():
                self.client.log_text(run_id, text, name)
            self._track_best(trial, result)
            fault("trial_after_final_report")
        self._progress(trials)

    def on_trial_complete(self, iteration, trials, trial, **info):
        run_id = self._child(trial)
        last = trial.last_result or {}
        if not last.get("zoo_done"):  # the scheduler stopped it: its final metrics were never computed
            self.client.set_tag(run_id, Tag.STOPPED_EARLY, f"by the scheduler at step {last.get('zoo_step', '?')}: "
                                "no final metrics")
        self.client.set_terminated(run_id, status="FINISHED")
        self._progress(trials)

    def on_trial_error(self, iteration, trials, trial, **info):
        run_id = self._child(trial)
        message = _error_text(trial)
        self.client.set_tag(run_id, Tag.ERROR, message[:5000])
        self.client.set_terminated(run_id, status="FAILED")
        where = getattr(trial, "error_file", None)
        self._log_failure(run_id, trial, where)
        print(f"[sweep] trial {self.name_of(trial.config)} failed: {message}" + (f" (traceback: {where})" if where else ""),
              flush=True)
        try:  # a full disk needs no frames: the sweep ends with the disk's one line
            frames = last_frames(Path(where).read_text()) if where and not FULL_TEXT.search(message) else []
        except OSError:
            frames = []
        for line in frames:
            print(f"    {line}", flush=True)
        self._progress(trials)

    def _log_failure(self, run_id: str, trial, error_file: str | None) -> None:
        """A failed trial's traceback (Tune's error.txt) and its stdout/stderr, as the run's `logs/` artifacts: they
        stay with the run when Tune's folders are gone or on another node."""
        folder = Path(getattr(trial, "local_path", None) or "")
        for path in [Path(error_file)] if error_file else []:
            if path.is_file():
                self.client.log_artifact(run_id, str(path), "logs")
        for name in ("stdout", "stderr"):
            if folder.name and (folder / name).is_file() and (folder / name).stat().st_size:
                self.client.log_artifact(run_id, str(folder / name), "logs")

    def _log_checkpoint(self, run_id: str, trial) -> None:
        """The trial's final checkpoint (from Tune's storage, wherever it ran) as the run's checkpoint artifact."""
        import tempfile

        if trial.checkpoint is None:
            return
        with tempfile.TemporaryDirectory() as tmp:
            self.client.log_artifacts(run_id, trial.checkpoint.to_directory(tmp), CHECKPOINT_ARTIFACT)

    def _track_best(self, trial, result):
        metric = self._best_metric()
        if metric is None or metric not in result:
            return
        value = float(result[metric])
        maximise = (self.spec.search.objectives[0][1] == "max") if self.spec.search else higher_is_better(metric)
        if self.best is None or (value > self.best[0] if maximise else value < self.best[0]):
            self.best = (value, self.name_of(trial.config))
            self._tag_best(trial, metric, value)

    def _tag_best(self, trial, metric: str, value: float) -> None:
        """The parent run names its best trial so far (a search: its sampled values too), as Tune's best result."""
        run_id = self._child(trial)
        tags = {Tag.BEST_TRIAL: self.name_of(trial.config), Tag.BEST_RUN: run_id,
                **{f"{Tag.BEST_VALUE}.{key}": str(v) for key, v in trial.config.get("search", {}).items()}}
        for key, text in tags.items():
            self.client.set_tag(self.parent_id, key, text)
        self.client.log_metric(self.parent_id, f"best/{metric_key(metric)}", value)

    def _progress(self, trials):
        """One line whenever the counts or the best value change."""
        done = sum(t.status == "TERMINATED" for t in trials)
        failed = sum(t.status == "ERROR" for t in trials)
        running = sum(t.status == "RUNNING" for t in trials)
        total = self.total
        if self.ended_before is None:
            self.ended_before = done + failed
        elapsed, ended_now = time.time() - self.started, done + failed - self.ended_before
        eta = f"{elapsed / ended_now * (total - done - failed) / 60:.1f} min" if ended_now else "?"
        best = f" | best {self._best_metric()} {self.best[0]:.4g} ({self.best[1]})" if self.best else ""
        state = (done, running, failed, best)
        if state != self.shown:
            self.shown = state
            print(f"[sweep] {done}/{total} done, {running} running, {failed} failed{best} | ETA {eta}", flush=True)

    def _best_metric(self):
        """A search's (first) objective, else the table's first metric."""
        if self.spec.search:
            return self.spec.search.objectives[0][0]
        return (self.spec.report.metrics or [None])[0]


def _error_text(trial) -> str:
    path = getattr(trial, "error_file", None) or ""
    try:
        text = Path(path).read_text() if path else ""
    except OSError:
        text = ""
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else "trial failed (no error file)"


def last_frames(text: str, frames: int = 3) -> list[str]:
    """The innermost `frames` frames of a Python traceback (file:line in function, and its source line)."""
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.lstrip().startswith('File "')]
    out = []
    for i in starts[-frames:]:
        out.append(lines[i].strip())
        if i + 1 < len(lines) and not lines[i + 1].lstrip().startswith(("File \"", "Traceback")):
            out.append("    " + lines[i + 1].strip())
    return out
