"""`zoo ui`: the MLflow UI on the project's store, bound to 127.0.0.1, opened on the latest sweep's view."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request

import mlflow

from registry import ConfigError
from zoo.store.backend import init_store
from zoo.store.uri import artifact_root, resolve_uri
from zoo.ui import urls


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until_up(url: str, server: subprocess.Popen, timeout: float = 120) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline and server.poll() is None:
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2):
                return True
        except OSError:
            time.sleep(0.5)
    return False


def main(port: int = 0, tracking_uri: str | None = None) -> int:


    if port:  # taken: one line now, rather than the server's log and a timeout
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                raise ConfigError(f"--port {port}: that port is in use on 127.0.0.1; pass another one, or no --port "
                                  "for a free one") from None
    uri = resolve_uri(tracking_uri)
    init_store(uri)
    port = port or free_port()
    base = f"http://127.0.0.1:{port}"
    cmd = [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--host", "127.0.0.1", "--port", str(port),
           "--workers", "1"]
    if artifact_root(uri):
        cmd += ["--default-artifact-root", artifact_root(uri)]
    print(f"[ui] MLflow UI on {uri}, starting at {base} (Ctrl-C stops it)", flush=True)
    # Its own process group, so stopping it also stops uvicorn's workers; no GenAI job runners (huey) are needed.
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    server = subprocess.Popen(cmd, env=env, start_new_session=True)
    for sig in (signal.SIGTERM, signal.SIGHUP):  # what a terminal, systemd or `timeout` sends: stop the server too
        signal.signal(sig, _exit_on)
    try:
        if not wait_until_up(base, server):
            print(f"zoo: error: the MLflow UI did not start on port {port} (is it taken? pass --port)", file=sys.stderr)
            return 1
        for what, url in urls(base, mlflow.MlflowClient(uri)):
            print(f"[ui] {what}:\n  {url}", flush=True)
        print("[ui] in any view: filter with tags.`zoo.sweep` = '<sweep>', group by a tag (fdm, idm, preset)",
              flush=True)
        return server.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        _stop(server)


def _exit_on(signum, frame) -> None:
    raise SystemExit(128 + signum)  # unwinds into main's finally, which stops the server's process group


def _stop(server: subprocess.Popen) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(server.pid, sig)
            server.wait(timeout=10)
            return
        except ProcessLookupError:
            return
        except subprocess.TimeoutExpired:
            continue
