"""A finished (or running) sweep read back from MLflow: its parent run, its spec and its trials as a DataFrame.

`open_sweep(target)` takes what a user types: a sweep name (`fdm_conditioning`), a sweep file, or a parent run id.
A name picks the newest parent run of that sweep in the store.
"""
from __future__ import annotations

import dataclasses
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Protocol

import pandas as pd
import yaml
from mlflow.exceptions import MlflowException
from omegaconf.errors import OmegaConfBaseException

from registry import ConfigError, closest
from zoo.store.names import row_label
from zoo.store.tags import Role, Tag, tag_filter
from zoo.store.uri import check_server, require_store, resolve_uri

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # no tqdm bars per downloaded file
RUN_ID = re.compile(r"^[0-9a-f]{32}$")


@dataclasses.dataclass
class SweepRuns:
    uri: str
    parent: object            # mlflow.entities.Run
    spec: dict                # the sweep spec as logged (sweep.json), or as read from its file
    runs: pd.DataFrame        # one row per trial: run_id, name, status, config (row label), latest metrics

    @property
    def name(self) -> str:
        return self.parent.data.tags.get(Tag.SWEEP, self.spec.get("name", "sweep"))

    @property
    def parent_id(self) -> str:
        return self.parent.info.run_id

    @property
    def report(self) -> dict:
        return self.spec.get("report") or {}

    @property
    def origin_id(self) -> str:
        """The parent's id where it was first logged: the same for the original and every import of it."""
        return origin_id(self.parent)


def origin_id(run) -> str:
    """A run's id in the store it was first logged to (an imported run keeps it as a tag; zoo/record)."""
    return run.data.tags.get(Tag.SOURCE_RUN, run.info.run_id)


def child_runs(client, parent_id: str, row_keys: list[str] | None = None) -> pd.DataFrame:
    """One row per trial run, in the order the sweep started them, with its latest metric values."""
    parent = client.get_run(parent_id)
    runs = client.search_runs([parent.info.experiment_id], tag_filter({Tag.PARENT: parent_id}),
                              max_results=5000)
    runs = sorted(runs, key=lambda r: r.info.start_time)
    rows = [{"run_id": r.info.run_id, "name": r.data.tags.get("mlflow.runName", r.info.run_id),
             "role": r.data.tags.get(Tag.ROLE, Role.TRIAL.value), "status": r.info.status, **r.data.metrics}
            for r in runs]
    df = pd.DataFrame(rows, columns=["run_id", "name", "role", "status"] if not rows else None)
    df = df[df["role"] == Role.TRIAL].reset_index(drop=True)
    df.insert(2, "config", [row_label(n, row_keys) for n in df["name"]])
    return df




def sweep_parents(client, name: str | None) -> list:
    experiments = [e.experiment_id for e in client.search_experiments()]
    query = tag_filter({Tag.ROLE: Role.PARENT, **({Tag.SWEEP: name} if name else {})})
    return client.search_runs(experiments, query, order_by=["attributes.start_time DESC"], max_results=1000)


def logged_spec(client, run_id: str) -> dict | None:
    with tempfile.TemporaryDirectory() as tmp:
        try:
            return json.loads(Path(client.download_artifacts(run_id, "sweep.json", tmp)).read_text())
        except (MlflowException, OSError, ValueError):  # missing or unreadable: fall back to the sweep file
            return None


class SweepFiles(Protocol):
    """The sweep files beside the store (zoo.sweep.stored.FILES): the names a typo is matched against, and the spec
    of a sweep whose parent logged none."""

    def names(self) -> list[str]: ...
    def spec(self, name: str) -> dict: ...


def open_sweep(target: str, tracking_uri: str | None = None, files: SweepFiles | None = None) -> SweepRuns:
    """A sweep of the store by its name (its newest parent), a sweep file's path, or its parent run id."""
    import mlflow

    uri = resolve_uri(tracking_uri)
    check_server(uri)
    require_store(uri)
    client = mlflow.MlflowClient(tracking_uri=uri)
    if RUN_ID.match(target):
        try:
            parent = client.get_run(target)
        except MlflowException:
            raise ConfigError(f"run {target} is not in {uri}; pass --tracking-uri for another store") from None
        if parent.data.tags.get(Tag.ROLE) != Role.PARENT:
            raise ConfigError(f"run {target} is not a sweep's parent run (its tag zoo.role is "
                              f"'{parent.data.tags.get(Tag.ROLE, 'unset')}'); pass the parent's id or the sweep name")
    else:
        path = Path(target)
        name = _spec_name(path) if path.suffix in (".yaml", ".yml") and path.is_file() else target
        found = sweep_parents(client, name)
        if not found:
            known = sorted({*(files.names() if files else []), *(r.data.tags[Tag.SWEEP] for r in sweep_parents(client, None))})
            if name in known:
                raise ConfigError(f"sweep '{name}' has no runs in {uri}: run `zoo sweep {name}` first, or pass "
                                  "--tracking-uri for another store")
            raise ConfigError(f"unknown sweep '{target}': {closest(target, known)}")
        parent = found[0]
    name = parent.data.tags.get(Tag.SWEEP, "")
    spec = logged_spec(client, parent.info.run_id) or (files.spec(name) if files else {"name": name})
    rows = (spec.get("report") or {}).get("rows") or None
    return SweepRuns(uri, parent, spec, child_runs(client, parent.info.run_id, rows))


def _spec_name(path: Path) -> str:
    from omegaconf import OmegaConf

    try:
        return str(OmegaConf.load(path).get("name", path.stem))
    except (yaml.YAMLError, OmegaConfBaseException, OSError):
        raise ConfigError(f"{path}: not valid YAML; fix it or pass the sweep's name or parent run id") from None
