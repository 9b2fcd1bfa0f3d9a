"""Runs in the store, every kind: created (a config's run, a sweep's parent, a results run), reopened on resume,
and what is logged into them (metrics once per step, figures, datasets, plugins, MLflow's source tags)."""
from __future__ import annotations

import json
import re
import subprocess
import tempfile
from pathlib import Path
from typing import Protocol

from zoo import PACKAGE_DIR, plugins
from zoo.store.keys import metric_key
from zoo.store.tags import Role, Tag

CHECKPOINT_ARTIFACT = "checkpoint"  # a finished run's final checkpoint (safetensors + state.json), in MLflow
SESSION_METRIC = "sweep/session_min"  # a parent run's minutes per `zoo sweep` session (one point per --resume)
RUN_ID = re.compile(r"^(runs:/)?([0-9a-f]{32})(/checkpoint)?/?$")


def run_reference(target: str) -> str | None:
    """The run id of `runs:/<id>`, `runs:/<id>/checkpoint` or a bare 32-hex id; None for anything else."""
    match = RUN_ID.match(str(target))
    return match.group(2) if match else None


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


class Logged(Protocol):
    """What a run of a config is created from (zoo.config.RunConfig)."""

    def params(self) -> dict[str, str]: ...  # the resolved config, flattened
    def tags(self) -> dict[str, str]: ...  # what the run is: preset, components, scale, seed, dataset
    def config_yaml(self) -> str: ...  # the resolved config.yaml


def create_run(client, experiment_id: str, run: Logged, run_name: str, tags: dict[str, str]) -> str:
    """A new run of this config: tagged from its first moment (the config's slots, then `tags`), its params
    (write-once) and its resolved config.yaml. Every run the zoo creates for a config is created here."""
    from mlflow.entities import Param

    run_id = client.create_run(experiment_id, run_name=run_name, tags={
        "mlflow.runName": run_name, **system_tags(), **run.tags(), **tags}).info.run_id
    params = [Param(k, v) for k, v in run.params().items()]
    for i in range(0, len(params), 100):  # MLflow's batch limit
        client.log_batch(run_id, params=params[i:i + 100])
    client.log_text(run_id, run.config_yaml(), "config.yaml")
    log_plugins(client, run_id)
    return run_id


def create_parent(client, experiment_id: str, sweep: str, spec_json: str, tags: dict[str, str],
                  description: str) -> str:
    """A sweep's parent run: its spec as `sweep.json`, `tags` (its hash, the command that reproduces it) and the
    sweep's plugins, as on each trial."""
    run = client.create_run(experiment_id, run_name=f"sweep {sweep}", tags={
        **system_tags(), Tag.SWEEP: sweep, Tag.ROLE: Role.PARENT.value, **tags, "mlflow.note.content": description})
    client.log_text(run.info.run_id, spec_json, "sweep.json")
    log_plugins(client, run.info.run_id)
    return run.info.run_id


def create_results_run(client, experiment_id: str, text: str) -> str:
    """A finished `results` run holding a RESULTS.md as it was written (`zoo results`)."""
    run = client.create_run(experiment_id, run_name="results", tags={Tag.ROLE: Role.RESULTS.value})
    client.log_text(run.info.run_id, text, "RESULTS.md")
    client.set_terminated(run.info.run_id, "FINISHED")
    return run.info.run_id


def log_plugins(client, run_id: str) -> None:
    """The plugin modules this process loaded, as `plugins/<module>.py` artifacts and two tags: a run that names a
    plugin's component can be rebuilt from the store (set ZOO_PLUGINS, put the files back)."""
    sources = plugins.recorded()
    if not sources:
        return
    for name, text in sources.items():
        client.log_text(run_id, text, f"plugins/{name}.py")
    client.set_tag(run_id, Tag.PLUGINS, ",".join(sources))
    client.set_tag(run_id, Tag.PLUGINS_HASH, plugins.digest(sources))


def reopen_run(client, run_id: str) -> None:
    """A resumed run, of any kind: RUNNING again, the interruption it recorded cleared."""
    client.update_run(run_id, status="RUNNING")
    if client.get_run(run_id).data.tags.get(Tag.ERROR):
        client.delete_tag(run_id, Tag.ERROR)
