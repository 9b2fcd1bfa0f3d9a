"""`zoo export SWEEP`: a finished sweep's parent, trials and pretrain run, written to a folder (zoo.record.folder).

An imported sweep exports as the original did: its runs under their original ids, import tags dropped, so a record
carried through any number of stores stays the same files.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import mlflow
import pandas as pd

from registry import ConfigError
from zoo import state_root
from zoo.record.folder import MANIFEST, Export, RunRecord, dumps, history_csv, is_export, manifest, run_json
from zoo.store.runs import CHECKPOINT_ARTIFACT
from zoo.store.sweeps import SweepRuns, origin_id
from zoo.store.tags import Tag, tag_filter
from zoo.sweep.parts import CODE_FILE, COMMIT, code_fingerprint

RECORD = "results"  # the project's record, in the repository: one export per sweep RESULTS.md reports
REMADE = ("tables", "report")  # artifacts `zoo table` and `zoo report` write again from the runs
IMPORT_TAGS = (Tag.SOURCE_RUN, Tag.EXPORT, Tag.IMPORTED)


def sweep_runs(client, sweep: SweepRuns) -> list:
    """The parent, then every child (trials, the pretrain run) in the order they started."""
    children = client.search_runs([sweep.parent.info.experiment_id], tag_filter({Tag.PARENT: sweep.parent_id}),
                                  max_results=50000)
    return [sweep.parent, *sorted(children, key=lambda r: (r.info.start_time, r.info.run_id))]


def history(client, run) -> pd.DataFrame:
    rows = [(m.key, m.step, m.timestamp, m.value) for key in run.data.metrics
            for m in client.get_metric_history(run.info.run_id, key)]
    return pd.DataFrame(rows, columns=["key", "step", "timestamp", "value"])


def record(client, run, ids: dict[str, str]) -> RunRecord:
    """`ids`: this store's run ids -> original ids; a tag naming one of the sweep's runs names its original."""
    tags = {k: ids.get(v, v) for k, v in run.data.tags.items() if k not in IMPORT_TAGS}
    inputs = [{"name": d.dataset.name, "digest": d.dataset.digest, "source_type": d.dataset.source_type,
               "source": d.dataset.source, "tags": {t.key: t.value for t in d.tags}}
              for d in run.inputs.dataset_inputs] if run.inputs else []
    return RunRecord(ids[run.info.run_id], run.info.run_name or "", run.info.status, run.info.start_time,
                     run.info.end_time, dict(run.data.params), tags, dict(run.data.metrics), inputs,
                     history(client, run), [])


def copy_artifacts(client, run_id: str, into: Path, checkpoints: bool) -> None:
    """The run's artifacts but the remade ones, and its checkpoint only when asked."""
    for entry in client.list_artifacts(run_id):
        if entry.path in REMADE or entry.path == CHECKPOINT_ARTIFACT and not checkpoints:
            continue
        into.mkdir(parents=True, exist_ok=True)
        client.download_artifacts(run_id, entry.path, str(into))


def write_code(folder: Path, commit: str) -> None:
    """The parent's code.json, when its commit is in this checkout and it carries none yet (an import keeps its)."""
    if (folder / CODE_FILE).exists() or not commit:
        return
    files = code_fingerprint(commit)
    if files is not None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / CODE_FILE).write_text(dumps({"commit": commit, "files": files}))


def write(folder: Path, export: Export, client, store_ids: dict[str, str], checkpoints: bool) -> None:
    for run in export.runs:
        base = folder / "runs" / run.run_id
        base.mkdir(parents=True)
        (base / "run.json").write_text(run_json(run))
        (base / "metrics.csv").write_text(history_csv(run.history))
        copy_artifacts(client, store_ids[run.run_id], base / "artifacts", checkpoints)
    write_code(folder / "runs" / export.parent / "artifacts", export.commit)
    (folder / MANIFEST).write_text(manifest(folder, export, checkpoints))  # last: a killed export has none


def replace(out: Path, built: Path) -> None:
    """Swap the new export into place; an older export of the same folder goes."""
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        out.rename(old / out.name)
        built.rename(out)
        shutil.rmtree(old)
    else:
        built.rename(out)


def size_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) / 1e6


def export_sweep(sweep: SweepRuns, out: Path | None, checkpoints: bool) -> tuple[Path, Export]:
    if sweep.parent.info.status == "RUNNING":
        raise ConfigError(f"sweep {sweep.name} (parent {sweep.parent_id}) is still running: export it once it ends")
    out = out or state_root() / RECORD / f"{sweep.name}-{sweep.origin_id[:8]}"
    if out.exists() and not is_export(out):
        raise ConfigError(f"--out {out} exists and is not a zoo export; give a new folder")
    client = mlflow.MlflowClient(sweep.uri)
    runs = sweep_runs(client, sweep)
    ids = {r.info.run_id: origin_id(r) for r in runs}
    records = [record(client, r, ids) for r in runs]
    export = Export(out, sweep.name, sweep.origin_id, client.get_experiment(sweep.parent.info.experiment_id).name,
                    sweep.parent.data.tags.get(COMMIT, ""), records)
    out.parent.mkdir(parents=True, exist_ok=True)
    built = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        write(built, export, client, {v: k for k, v in ids.items()}, checkpoints)
        replace(out, built)
    finally:
        shutil.rmtree(built, ignore_errors=True)
    return out, export
