"""The export folder, format version 1: text a `git diff` reads, every file listed with its size and hash.

    export.json                    format, version, sweep, original parent id, experiment, commit, run ids (parent
                                   first), and every other file with its bytes and sha256 (a truncated file shows)
    runs/<id>/run.json             name, status, start and end times, params, tags, final metrics, dataset inputs
    runs/<id>/metrics.csv          every logged point: key, step, timestamp (ms), value
    runs/<id>/artifacts/...        config.yaml, sweep.json, code.json, figures/; checkpoint/ with --checkpoints

JSON with sorted keys and CSV rather than parquet: a sweep's histories are small (see the README), and a record in
git should show what changed between two exports line by line.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from pathlib import Path, PurePosixPath

import pandas as pd

from registry import ConfigError

FORMAT = "lam-zoo sweep export"
VERSION = 1
MANIFEST = "export.json"
HISTORY = ["key", "step", "timestamp", "value"]


@dataclasses.dataclass
class RunRecord:
    run_id: str                 # its id in the store it was first logged to
    name: str
    status: str
    start_time: int
    end_time: int | None
    params: dict[str, str]
    tags: dict[str, str]
    metrics: dict[str, float]   # final values, as the store reported them
    inputs: list[dict]          # dataset inputs: name, digest, source_type, source, context
    history: pd.DataFrame       # HISTORY columns, every point
    artifacts: list[str]        # artifact paths, relative to the run's artifacts folder


@dataclasses.dataclass
class Export:
    folder: Path
    sweep: str
    parent: str                 # the original parent run id: names this export in any store it is imported into
    experiment: str
    commit: str
    runs: list[RunRecord]       # the parent first, then its children by start time

    def artifacts_dir(self, run_id: str) -> Path:
        return self.folder / "runs" / run_id / "artifacts"


def dumps(obj) -> str:
    return json.dumps(obj, sort_keys=True, indent=1, ensure_ascii=False) + "\n"


def history_csv(history: pd.DataFrame) -> str:
    ordered = history[HISTORY].sort_values(HISTORY, kind="stable")
    return ordered.to_csv(index=False, lineterminator="\n")


def run_json(run: RunRecord) -> str:
    return dumps({"name": run.name, "status": run.status, "start_time": run.start_time, "end_time": run.end_time,
                  "params": run.params, "tags": run.tags, "metrics": run.metrics, "inputs": run.inputs})


def file_entry(path: Path) -> dict:
    data = path.read_bytes()
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def manifest(folder: Path, export: Export, checkpoints: bool) -> str:
    """export.json for a folder whose other files are all written."""
    files = {p.relative_to(folder).as_posix(): file_entry(p) for p in sorted(folder.rglob("*"))
             if p.is_file() and p.name != MANIFEST}
    return dumps({"format": FORMAT, "version": VERSION, "sweep": export.sweep, "parent": export.parent,
                  "experiment": export.experiment, "commit": export.commit, "checkpoints": checkpoints,
                  "runs": [r.run_id for r in export.runs], "files": files})


def read_export(folder: Path) -> Export:
    """The export in `folder`, every file checked against export.json and parsed; one-line ConfigError otherwise."""
    head = _manifest(folder)
    files = head["files"]
    for rel, want in files.items():
        _check_file(folder, rel, want)
    try:
        runs = [_read_run(folder, run_id, files) for run_id in head["runs"]]
        return Export(folder, str(head["sweep"]), str(head["parent"]), str(head["experiment"]),
                      str(head.get("commit") or ""), runs)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ConfigError(f"{folder}: malformed export ({type(err).__name__}: {err}); export the sweep again") from None


def is_export(folder: Path) -> bool:
    return (folder / MANIFEST).is_file()


def _manifest(folder: Path) -> dict:
    if not folder.is_dir():
        raise ConfigError(f"{folder}: no such folder; give a folder `zoo export` wrote")
    path = folder / MANIFEST
    if not path.is_file():
        raise ConfigError(f"{folder} is not a zoo export (it has no {MANIFEST}); give a folder `zoo export` wrote")
    try:
        head = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError):
        raise ConfigError(f"{path} is not valid JSON (truncated?); export the sweep again") from None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise ConfigError(f"{folder} is not a zoo export ({MANIFEST} does not say format '{FORMAT}')")
    version = head.get("version")
    if not isinstance(version, int) or version < 1:
        raise ConfigError(f"{path}: format version {version!r} is not a version; export the sweep again")
    if version > VERSION:
        raise ConfigError(f"{folder} is format version {version}, newer than this zoo reads ({VERSION}): update zoo "
                          "to import it")
    if not isinstance(head.get("files"), dict) or not isinstance(head.get("runs"), list) or not head["runs"]:
        raise ConfigError(f"{path} lists no files or no runs; export the sweep again")
    return head


def _check_file(folder: Path, rel: str, want: dict) -> None:
    parts = PurePosixPath(rel).parts
    if PurePosixPath(rel).is_absolute() or ".." in parts:
        raise ConfigError(f"{folder}/{MANIFEST} names a file outside the export ({rel})")
    path = folder / rel
    if not path.is_file():
        raise ConfigError(f"{folder} is incomplete: {rel} is missing; export the sweep again")
    have = file_entry(path)
    if have["bytes"] != want.get("bytes"):
        raise ConfigError(f"{folder}/{rel} has {have['bytes']} bytes, the export wrote {want.get('bytes')} "
                          "(truncated or edited); export the sweep again")
    if have["sha256"] != want.get("sha256"):
        raise ConfigError(f"{folder}/{rel} is not the file the export wrote (its sha256 differs); export the sweep "
                          "again")


def _read_run(folder: Path, run_id: str, files: dict) -> RunRecord:
    base = f"runs/{run_id}"
    for rel in (f"{base}/run.json", f"{base}/metrics.csv"):
        if rel not in files:
            raise ConfigError(f"{folder}/{MANIFEST} lists run {run_id} but not its {rel.rsplit('/', 1)[1]}")
    info = json.loads((folder / base / "run.json").read_text())
    history = pd.read_csv(io.StringIO((folder / base / "metrics.csv").read_text()), dtype={"key": str},
                          keep_default_na=False, na_values={"value": [""]})
    if list(history.columns) != HISTORY:
        raise ConfigError(f"{folder}/{base}/metrics.csv has columns {list(history.columns)}, not {HISTORY}")
    history = history.astype({"step": "int64", "timestamp": "int64", "value": "float64"})
    prefix = f"{base}/artifacts/"
    artifacts = sorted(rel[len(prefix):] for rel in files if rel.startswith(prefix))
    return RunRecord(run_id, str(info["name"]), str(info["status"]), int(info["start_time"]),
                     None if info["end_time"] is None else int(info["end_time"]),
                     {str(k): str(v) for k, v in info["params"].items()},
                     {str(k): str(v) for k, v in info["tags"].items()},
                     {str(k): float(v) for k, v in info["metrics"].items()}, list(info["inputs"]), history,
                     artifacts)
