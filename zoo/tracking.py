"""MLflow: a store initialised once, flattened params, one-call logging helpers, runs and trackers, checkpoint fetch
(the store's vocabulary and URIs are in zoo/store)."""
from __future__ import annotations

import contextlib
import json
import os
import re
import subprocess
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from filelock import FileLock
from omegaconf import DictConfig, OmegaConf

from zoo import PACKAGE_DIR
from zoo.store.keys import metric_key
from zoo.store.tags import Tag
from zoo.store.uri import artifact_root, check_server, resolve_uri

if TYPE_CHECKING:  # zoo.config imports torch and Hydra: the store's readers (zoo results, export) do without
    from zoo.config import RunConfig

EXPERIMENT = "lam-zoo"
CHECKPOINT_ARTIFACT = "checkpoint"  # a finished run's final checkpoint (safetensors + state.json), in MLflow
SESSION_METRIC = "sweep/session_min"  # a parent run's minutes per `zoo sweep` session (one point per --resume)
RUN_ID = re.compile(r"^(runs:/)?([0-9a-f]{32})(/checkpoint)?/?$")


def experiment_name(configured: str | None = None) -> str:
    """$MLFLOW_EXPERIMENT_NAME, else the config's tracking.experiment, else lam-zoo."""
    return os.environ.get("MLFLOW_EXPERIMENT_NAME") or configured or EXPERIMENT


def init_store(uri: str, experiment: str | None = None) -> str:
    """Create the store and experiment once, under a file lock (concurrent migrations of a new SQLite file race).
    A new SQLite store is built under a temporary name and renamed into place, so a kill during MLflow's migrations
    never leaves a half-made store behind. Returns the experiment id."""
    import logging

    import mlflow
    from sqlalchemy.exc import SQLAlchemyError

    from registry import ConfigError

    for name in ("mlflow.store.db.utils", "alembic"):  # "Creating initial MLflow database tables..." is noise
        logging.getLogger(name).setLevel(logging.WARNING)
    check_server(uri)
    experiment = experiment_name(experiment)
    lock = None
    if uri.startswith("sqlite:///"):
        db = Path(uri[len("sqlite:///"):])
        db.parent.mkdir(parents=True, exist_ok=True)
        lock = FileLock(str(db) + ".lock")
    try:
        with lock if lock else contextlib.nullcontext():
            if lock and not db.exists():
                building = db.with_name(f".{db.name}.creating")
                building.unlink(missing_ok=True)  # a killed creator's leftover
                mlflow.MlflowClient(tracking_uri=f"sqlite:///{building}").create_experiment(
                    experiment, artifact_location=artifact_root(uri))
                os.replace(building, db)
                _forget_stores(f"sqlite:///{building}", uri)
            client = mlflow.MlflowClient(tracking_uri=uri)
            found = client.get_experiment_by_name(experiment)
            if found is not None:
                return found.experiment_id
            return client.create_experiment(experiment, artifact_location=artifact_root(uri))
    except SQLAlchemyError as err:
        first = str(err).strip().splitlines()[0]
        raise ConfigError(f"the MLflow store {uri} cannot be opened ({first}); it may be a half-made store from a "
                          "process killed while creating it (older zoo versions): move it aside to start a new "
                          "one") from None


def _forget_stores(*uris: str) -> None:
    """A store deleted and made anew within one process (a notebook, a test): MLflow caches each URI's store object
    and SQLAlchemy engine, whose pooled connection still reads the deleted file. Private MLflow state, so best effort."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore
    from mlflow.tracking._tracking_service import utils

    with contextlib.suppress(AttributeError):
        type(utils._tracking_store_registry)._get_store_with_resolved_uri.cache_clear()
    for uri in uris:
        engine = getattr(SqlAlchemyStore, "_engine_map", {}).pop(uri, None)
        if engine is not None:
            engine.dispose()


def flatten(cfg: DictConfig) -> dict[str, str]:
    """The resolved config as MLflow params: dotted keys, values as strings (MLflow caps them at 6000 chars).

    A component's sizes are logged as they apply at the run's scale (`fdm.depth`), not per scale, so runs compare
    on what was built."""
    from zoo.config import MODEL_SLOTS, component_node

    out: dict[str, str] = {}
    container = OmegaConf.to_container(cfg, resolve=True)
    for slot in MODEL_SLOTS:
        if slot in cfg:
            container[slot] = OmegaConf.to_container(component_node(cfg, slot), resolve=True)

    def walk(node, prefix):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}{k}.")
        else:
            out[prefix[:-1]] = str(node)[:6000]

    walk(container, "")
    return out


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=PACKAGE_DIR, capture_output=True, text=True, check=False,
                              timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def system_tags() -> dict[str, str]:
    """MLflow's own source tags, as `mlflow run` would set them: the UI shows commit, user and entry point."""
    import getpass

    from mlflow.utils.mlflow_tags import MLFLOW_GIT_COMMIT, MLFLOW_SOURCE_NAME, MLFLOW_SOURCE_TYPE, MLFLOW_USER

    try:
        user = getpass.getuser()
    except (KeyError, OSError):
        user = "unknown"
    tags = {MLFLOW_USER: user, MLFLOW_SOURCE_NAME: "zoo", MLFLOW_SOURCE_TYPE: "LOCAL"}
    commit = git_commit()
    if commit != "unknown":
        tags[MLFLOW_GIT_COMMIT] = commit
    return tags


def run_tags(run: RunConfig) -> dict[str, str]:
    """What a run is: its preset (the one it started from, so `tags.preset = 'act_lam'` finds every run built on it),
    with `zoo.changed` naming the slots changed from it, every slot's component, and its seed."""
    from zoo.config import changed_slots

    preset = run.preset
    changed = changed_slots(run)
    return {
        **system_tags(),
        "preset": preset,
        **({Tag.BASE_PRESET: preset, Tag.CHANGED: " ".join(f"{k}={v}" for k, v in changed.items())}
           if changed else {}),
        **{slot: part.entry.name for slot, part in run.parts.items()},
        "scale": run.scale,
        "seed": str(run.seed),
        "dataset": str(run.yaml.data.get("name", run.yaml.data.get("source", "unknown"))),  # as written
    }


def log_dataset(client, run_id: str, name: str, digest: str, source: str) -> None:
    """The run's training data as an MLflow dataset input (the UI's Dataset column): name, content hash, where."""
    from mlflow.entities import Dataset, DatasetInput, InputTag

    dataset = Dataset(name=name, digest=digest[:36], source_type="local", source=json.dumps({"uri": source}))
    if not any(d.dataset.digest == dataset.digest for d in client.get_run(run_id).inputs.dataset_inputs):
        client.log_inputs(run_id, [DatasetInput(dataset, [InputTag("mlflow.data.context", "training")])])


def log_png(client, run_id: str, name: str, png: bytes) -> None:
    """A figure as `figures/<name>.png` of a run."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / (name if name.endswith(".png") else f"{name}.png")
        path.write_bytes(png)
        client.log_artifact(run_id, str(path), "figures")


def logged_steps(client, run_id: str) -> set[tuple[str, int]]:
    """Every (metric key, step) already in a run: a resumed run skips them, so no step is logged twice."""
    run = client.get_run(run_id)
    return {(key, m.step) for key in run.data.metrics for m in client.get_metric_history(run_id, key)}


def new_metrics(values: dict[str, float], step: int, logged: set[tuple[str, int]], now: int) -> list:
    """The MLflow Metric entities of `values` at `step` not yet in `logged` (which they are added to)."""
    from mlflow.entities import Metric

    fresh = [Metric(metric_key(k), float(v), now, step) for k, v in values.items()
             if (metric_key(k), step) not in logged]
    logged.update((m.key, step) for m in fresh)
    return fresh


def create_run(client, experiment_id: str, run: RunConfig, run_name: str, tags: dict[str, str]) -> str:
    """A new run of this config: tagged from its first moment (the config's slots, then `tags`), its params
    (write-once) and its resolved config.yaml. Every run the zoo creates for a config is created here."""
    from mlflow.entities import Param

    from zoo.config import resolved

    run_id = client.create_run(experiment_id, run_name=run_name,
                               tags={"mlflow.runName": run_name, **run_tags(run), **tags}).info.run_id
    params = [Param(k, v) for k, v in flatten(run.yaml).items()]
    for i in range(0, len(params), 100):  # MLflow's batch limit
        client.log_batch(run_id, params=params[i:i + 100])
    client.log_text(run_id, OmegaConf.to_yaml(resolved(run.yaml)), "config.yaml")
    log_plugins(client, run_id)
    return run_id


def log_plugins(client, run_id: str) -> None:
    """The plugin modules this process loaded, as `plugins/<module>.py` artifacts and two tags: a run that names a
    plugin's component can be rebuilt from the store (set ZOO_PLUGINS, put the files back)."""
    from zoo import plugins

    sources = plugins.recorded()
    if not sources:
        return
    for name, text in sources.items():
        client.log_text(run_id, text, f"plugins/{name}.py")
    client.set_tag(run_id, Tag.PLUGINS, ",".join(sources))
    client.set_tag(run_id, Tag.PLUGINS_HASH, plugins.digest(sources))


def reopen_run(client, run_id: str) -> set[tuple[str, int]]:
    """A resumed run: RUNNING again, the interruption it recorded cleared; -> the (metric, step) points it holds."""
    client.update_run(run_id, status="RUNNING")
    if client.get_run(run_id).data.tags.get(Tag.ERROR):
        client.delete_tag(run_id, Tag.ERROR)
    return logged_steps(client, run_id)


class Tracker(Protocol):
    """What `train` logs into: MlflowTracker (zoo train), a sweep trial's TuneReporter (zoo/sweep/worker.py), the
    pretrain stage's child tracker, or NullTracker."""

    def start(self, run: RunConfig, run_name: str, run_id: str | None = None) -> str | None:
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

    def start(self, run: RunConfig, run_name: str, run_id: str | None = None, tags: dict | None = None) -> str:
        """A new run (with `tags` from its first moment), or the given one reopened (resume). Params are written
        once, on creation."""
        if run_id and not self.holds(run_id):
            run_id = None  # a run of another (or a deleted) store: this store gets a new one
        if run_id:  # resumed: the steps between its last checkpoint and the interruption are already logged
            self.run_id, self.logged = run_id, reopen_run(self.client, run_id)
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



def run_reference(target: str) -> str | None:
    """The run id of `runs:/<id>`, `runs:/<id>/checkpoint` or a bare 32-hex id; None for anything else."""
    match = RUN_ID.match(str(target))
    return match.group(2) if match else None


def fetch_checkpoint(run_id: str, uri: str | None) -> Path:
    """A run's final checkpoint folder: its own run dir when this machine has it intact (the fast path), else the
    `checkpoint/` artifact downloaded from the store into .cache/downloads/<run id> (any machine, any store)."""
    import mlflow
    from mlflow.exceptions import MlflowException

    from registry import ConfigError
    from zoo import cache_dir, checkpoint

    uri = resolve_uri(uri)
    check_server(uri)
    client = mlflow.MlflowClient(tracking_uri=uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise ConfigError(f"runs:/{run_id}: no such run in {uri}; check the id, or pass --tracking-uri") from None
    local = run.data.tags.get(Tag.RUN_DIR)
    if local and Path(local).is_dir():
        found = checkpoint.latest(Path(local))
        if found is not None and checkpoint.read_state(found).get("run_id") in (run_id, None):  # None: a trial's
            return found
    folder = cache_dir("downloads", run_id)
    if checkpoint.broken(folder / CHECKPOINT_ARTIFACT) is None:
        return folder / CHECKPOINT_ARTIFACT
    if not any(a.path == CHECKPOINT_ARTIFACT for a in client.list_artifacts(run_id)):
        raise ConfigError(f"runs:/{run_id} has no {CHECKPOINT_ARTIFACT} artifact (it has not finished, or an older "
                          "zoo logged it) and its run dir is not on this machine; pass a checkpoint folder instead")
    folder.mkdir(parents=True, exist_ok=True)
    path = Path(client.download_artifacts(run_id, CHECKPOINT_ARTIFACT, str(folder)))
    reason = checkpoint.broken(path)
    if reason:
        raise ConfigError(f"runs:/{run_id}: the downloaded checkpoint is incomplete ({reason}); delete {folder} and "
                          "retry")
    return path
