"""`zoo import DIR`: exported sweeps loaded into any MLflow store or server, as the original grouped them.

Every folder is read and checked whole before the store is touched. Each run gets a new id, keeps its original one
as `zoo.source_run_id`, and its tags that named a run of the sweep (mlflow.parentRunId, zoo.best_run_id) name the
new ids. A run is marked `zoo.imported` last, so a second import finds what a first one finished and makes only the
rest: a killed import's unfinished runs are deleted and made again; a store that holds the original runs, or a
finished import of them, gets nothing.
"""
from __future__ import annotations

from pathlib import Path

import mlflow
from mlflow.entities import Dataset, DatasetInput, InputTag, Metric, Param, RunTag, ViewType

from zoo.record.folder import Export, RunRecord, is_export
from zoo.store.backend import init_store
from zoo.store.tags import Tag, tag_filter
from zoo.store.uri import shown_uri

BATCH = {"params": 100, "tags": 100, "metrics": 1000}  # MLflow's log_batch limits


def export_folders(path: Path) -> list[Path]:
    """An export folder, or a folder of them (the record, `results/`)."""
    if path.is_dir() and not is_export(path):
        inner = sorted(d for d in path.iterdir() if d.is_dir() and is_export(d))
        if inner:
            return inner
    return [path]


def present(client, export: Export) -> dict[str, str]:
    """Original id -> this store's id of every run of `export` the store already holds whole."""
    experiments = [e.experiment_id for e in client.search_experiments()]
    held: dict[str, str] = {}
    for run in client.search_runs(experiments, tag_filter({Tag.EXPORT: export.parent}), ViewType.ACTIVE_ONLY,
                                  max_results=50000):
        if run.data.tags.get(Tag.IMPORTED):
            held[run.data.tags[Tag.SOURCE_RUN]] = run.info.run_id
        else:  # a killed import's: made again
            client.delete_run(run.info.run_id)
    ids = ", ".join(f"'{r.run_id}'" for r in export.runs)
    for run in client.search_runs(experiments, f"attributes.run_id IN ({ids})", ViewType.ACTIVE_ONLY,
                                  max_results=50000):
        held[run.info.run_id] = run.info.run_id  # the store it was exported from
    return held


def batches(items: list, size: int) -> list[list]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def fill(client, run_id: str, run: RunRecord, export: Export, ids: dict[str, str]) -> None:
    """Everything of `run` into the new run `run_id`; its status and the zoo.imported mark last."""
    tags = [RunTag(k, ids.get(v, v)) for k, v in sorted(run.tags.items())]
    params = [Param(k, v) for k, v in sorted(run.params.items())]
    metrics = [Metric(r.key, float(r.value), int(r.timestamp), int(r.step)) for r in run.history.itertuples()]
    for chunk in batches(tags, BATCH["tags"]):
        client.log_batch(run_id, tags=chunk)
    for chunk in batches(params, BATCH["params"]):
        client.log_batch(run_id, params=chunk)
    for chunk in batches(metrics, BATCH["metrics"]):
        client.log_batch(run_id, metrics=chunk)
    if run.inputs:
        client.log_inputs(run_id, [DatasetInput(Dataset(d["name"], d["digest"], d["source_type"], d["source"]),
                                                [InputTag(k, v) for k, v in d["tags"].items()]) for d in run.inputs])
    if run.artifacts:
        client.log_artifacts(run_id, str(export.artifacts_dir(run.run_id)))
    if run.status != "RUNNING":
        client.set_terminated(run_id, run.status, end_time=run.end_time)
    client.set_tag(run_id, Tag.IMPORTED, export.parent)


def import_export(export: Export, uri: str) -> str:
    """Load one validated export into the store at `uri`; -> the line that says what it did."""
    client = mlflow.MlflowClient(uri)
    experiment_id = init_store(uri, export.experiment)
    ids = present(client, export)
    missing = [r for r in export.runs if r.run_id not in ids]
    if not missing:
        return (f"sweep {export.sweep} (parent {export.parent}) is already in {shown_uri(uri)}: nothing imported "
                f"from {export.folder}")
    for run in missing:  # every id first: a tag may name a run made after it (the parent's zoo.best_run_id)
        ids[run.run_id] = client.create_run(experiment_id, start_time=run.start_time, run_name=run.name, tags={
            Tag.SOURCE_RUN: run.run_id, Tag.EXPORT: export.parent}).info.run_id
    for run in missing:
        fill(client, ids[run.run_id], run, export, ids)
    had = len(export.runs) - len(missing)
    return (f"imported sweep {export.sweep} into {shown_uri(uri)}: {len(missing)} runs, parent {ids[export.parent]} "
            f"(exported as {export.parent}) from {export.folder}" + (f"; {had} were there already" if had else ""))
