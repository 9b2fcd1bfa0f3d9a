"""Which MLflow store: a tracking URI made absolute, named for a report or a cache, checked before use."""
from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

from registry import ConfigError
from zoo import state_root


def default_uri() -> str:
    return f"sqlite:///{state_root() / 'mlruns' / 'mlflow.db'}"


def resolve_uri(uri: str | None) -> str:
    """`uri` (--tracking-uri), else $MLFLOW_TRACKING_URI, else the project's SQLite store; always absolute: trials run
    in other working directories, where a relative one logs to a throwaway store."""
    uri = uri or os.environ.get("MLFLOW_TRACKING_URI")
    if not uri:
        return default_uri()
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        return f"sqlite:///{Path(uri[len('sqlite:///'):]).resolve()}"
    if uri.startswith("file:") or "://" not in uri:
        return plain_path_uri(uri)
    return uri


def plain_path_uri(uri: str) -> str:
    """`--tracking-uri mlruns` or the path of mlflow.db, as an MLflow user would guess: that SQLite store (a folder
    means its mlflow.db). MLflow's own reading, a file store, is in maintenance mode and fails with a traceback."""
    path = Path(uri.removeprefix("file://").removeprefix("file:")).expanduser().resolve()
    if path.is_dir() or not path.suffix:
        if (path / "meta.yaml").is_file() or (path / "0" / "meta.yaml").is_file():
            raise ConfigError(f"{path} is an MLflow file store, which zoo does not write: give a SQLite store "
                              f"(--tracking-uri {path}/mlflow.db makes one there) or an http:// server")
        path = path / "mlflow.db"
    return f"sqlite:///{path}"


def shown_uri(uri: str) -> str:
    """A store as a report names it: a local one relative to the project folder (`mlruns/mlflow.db`), so a report
    carries no machine's absolute paths; a server as its URI."""
    if uri.startswith("sqlite:///"):
        path = Path(uri[len("sqlite:///"):])
        with contextlib.suppress(ValueError):
            return str(path.resolve().relative_to(state_root()))
        return path.name
    return uri


def store_id(uri: str) -> str:
    """A short name for a store, for the local caches that belong to one store (run dirs, sweep state)."""
    return hashlib.sha256(resolve_uri(uri).encode()).hexdigest()[:8]


def artifact_root(uri: str) -> str | None:
    """Artifacts of a local SQLite store sit beside it (MLflow's default is relative to the CWD)."""
    if uri.startswith("sqlite:///"):
        return (Path(uri[len("sqlite:///"):]).parent / "artifacts").as_uri()
    return None


def require_store(uri: str) -> None:
    """Commands that read a store (table, report, results) fail on a missing local one, without creating it."""
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).is_file():
        raise ConfigError(f"no MLflow store at {uri[len('sqlite:///'):]}: run a sweep first (zoo sweep NAME), or pass "
                          "--tracking-uri for another store")


def check_server(uri: str, timeout: float = 5.0) -> None:
    """An http(s) tracking server must answer now: MLflow's own client retries for minutes before it says so."""
    import urllib.error
    import urllib.request

    if not uri.startswith(("http://", "https://")):
        return
    try:
        urllib.request.urlopen(f"{uri.rstrip('/')}/health", timeout=timeout).close()
    except urllib.error.HTTPError:  # it answered (a proxy or an older server without /health): reachable
        return
    except (urllib.error.URLError, OSError) as err:
        reason = getattr(err, "reason", err)
        raise ConfigError(f"the MLflow tracking server {uri} does not answer ({reason}); start it (`mlflow server "
                          "...`) or fix --tracking-uri / MLFLOW_TRACKING_URI") from None
