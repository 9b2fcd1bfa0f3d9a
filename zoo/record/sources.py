"""Where `zoo results` reads runs: the project's record (`results/`, the exports RESULTS.md reports) and the store.

The record is imported once into a store of its own under .cache/record/, keyed by the exports' manifests, so every
reader of a store (open_sweep, the parts check) reads it unchanged. A sweep run held by both (the store it was
exported from, or an import of it) is one run, the record's copy, so RESULTS.md reads the same on a clone without
the store.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
from pathlib import Path

import mlflow
from filelock import FileLock

from registry import ConfigError
from zoo import cache_dir, state_root
from zoo.record.export import RECORD
from zoo.record.folder import MANIFEST, VERSION, is_export, read_export
from zoo.record.load import import_export
from zoo.store.backend import _forget_stores
from zoo.store.sweeps import SweepRuns, origin_id, sweep_parents
from zoo.store.uri import check_server, resolve_uri, shown_uri
from zoo.sweep.stored import open_sweep

RECORD_ENV = "ZOO_RECORD"  # another record folder; empty: read none (the tests' default)


def record_folder() -> Path | None:
    value = os.environ.get(RECORD_ENV)
    if value is None:
        return state_root() / RECORD
    return Path(value) if value else None


def record_exports(folder: Path | None) -> list[Path]:
    return sorted(d for d in folder.iterdir() if d.is_dir() and is_export(d)) if folder and folder.is_dir() else []


def record_store(folder: Path | None) -> str | None:
    """The URI of a store holding every export in `folder` (built on first use); None when it holds none."""
    exports = record_exports(folder)
    if not exports:
        return None
    key = hashlib.sha256(str(VERSION).encode() + b"".join(d.name.encode() + (d / MANIFEST).read_bytes()
                                                       for d in exports)).hexdigest()
    home = cache_dir("record", key[:16])
    uri = f"sqlite:///{home / 'mlflow.db'}"
    home.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(home) + ".lock"):
        if (home / "complete").exists():
            return uri
        checked = [read_export(d) for d in exports]  # a broken export is one line before anything is built
        shutil.rmtree(home, ignore_errors=True)  # a build killed half-way
        _forget_stores(uri)
        for export in checked:
            import_export(export, uri)
        (home / "complete").touch()
    return uri


@dataclasses.dataclass
class Sources:
    uris: list[str]            # the record's store first: a run in both is the record's
    record: str | None         # the record's store
    folder: Path | None        # the record's folder

    def label(self, uri: str) -> str:
        if uri == self.record and self.folder is not None:
            shown = self.folder.relative_to(state_root()) if self.folder.is_relative_to(state_root()) else self.folder
            return f"the record `{shown}/`"
        return f"the MLflow store `{shown_uri(uri)}`"

    def parents(self, name: str | None) -> list[tuple[str, object]]:
        """(store, parent run) of every run of sweep `name` (any when None), newest first, each run once."""
        seen, out = set(), []
        for uri in self.uris:
            for parent in sweep_parents(mlflow.MlflowClient(uri), name):
                if origin_id(parent) not in seen:
                    seen.add(origin_id(parent))
                    out.append((uri, parent))
        return sorted(out, key=lambda p: p[1].info.start_time, reverse=True)

    def newest(self, name: str) -> SweepRuns | None:
        found = self.parents(name)
        return open_sweep(found[0][1].info.run_id, found[0][0]) if found else None


def open_sources(tracking_uri: str | None) -> tuple[Sources, str | None]:
    """The record and the store; -> also the store's URI when it exists (None: a clone with the record alone)."""
    uri = resolve_uri(tracking_uri)
    check_server(uri)
    folder = record_folder()
    record = record_store(folder)
    store = None if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).is_file() else uri
    if record is None and store is None:
        record_note = f" and no record in {folder}" if folder else ""
        raise ConfigError(f"no MLflow store at {uri[len('sqlite:///'):]}{record_note}: run a sweep first (zoo sweep "
                          "NAME), or pass --tracking-uri for another store")
    return Sources([u for u in (record, store) if u], record, folder), store
