"""The MLflow store itself: made once (under a lock, never half), its experiment, and MLflow's cached handles."""
from __future__ import annotations

import contextlib
import os
import shutil
import sqlite3
from pathlib import Path

from filelock import FileLock

from zoo.store.uri import artifact_root, check_server

EXPERIMENT = "lam-zoo"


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
                _create_migrated(building, experiment, artifact_root(uri))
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


def _create_migrated(db: Path, experiment: str, artifact_location: str) -> None:
    """A new SQLite store at `db` holding `experiment`, copied from this MLflow version's empty template: MLflow's
    ~70 migrations of a new file take seconds, paid by every new store (each test's, each ZOO_HOME's). A template
    that cannot be made or read falls back to migrating in place."""
    import mlflow
    from sqlalchemy.exc import SQLAlchemyError

    def create():  # on a copy, only the experiment; on an empty file, MLflow's migrations first
        mlflow.MlflowClient(tracking_uri=f"sqlite:///{db}").create_experiment(
            experiment, artifact_location=artifact_location)

    template = _template()
    if template is not None:
        shutil.copyfile(template, db)  # a full disk is the caller's one-line error, as it is for a migration
        try:
            return create()
        except (SQLAlchemyError, mlflow.MlflowException):  # a damaged template: made anew next time
            template.unlink(missing_ok=True)
            _forget_stores(f"sqlite:///{db}")
            db.unlink(missing_ok=True)
    create()


def _template() -> Path | None:
    """An empty, migrated store for this MLflow version in the user's cache (~/.cache/lam-zoo), made once per machine.
    Its Default experiment is removed: MLflow re-creates it in each copy, pointing at that copy's own artifacts."""
    import mlflow

    try:
        folder = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "lam-zoo"
        template = folder / f"mlflow-{mlflow.__version__}-empty.db"
        if not template.exists():
            folder.mkdir(parents=True, exist_ok=True)
            with FileLock(str(template) + ".lock"):
                if not template.exists():
                    building = template.with_name(f".{template.name}.creating")
                    building.unlink(missing_ok=True)
                    mlflow.MlflowClient(tracking_uri=f"sqlite:///{building}").search_experiments()
                    _forget_stores(f"sqlite:///{building}")
                    with contextlib.closing(sqlite3.connect(building)) as db, db:
                        db.execute("DELETE FROM experiments")
                    os.replace(building, template)
    except (OSError, RuntimeError):  # a read-only home, or none: each store migrates itself
        return None
    return template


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
