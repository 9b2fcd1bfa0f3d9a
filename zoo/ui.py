"""`zoo ui`: the MLflow UI on the project's store, bound to 127.0.0.1, opened on the latest sweep.

Each sweep gets a saved view of its experiment (an MLflow "shared view state", stored as the experiment tag
`mlflow.sharedViewState.<sweep>`): its trials filtered by `tags.zoo.sweep`, grouped by the components the sweep
varies (group means shown), with its report metrics as columns. The printed URLs open that view and the
side-by-side comparison of the latest sweep's trials.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request

from zoo.store.keys import metric_key
from zoo.store.tags import Role, Tag, tag_filter
from zoo.store.uri import artifact_root, resolve_uri
from zoo.sweep.names import trial_params
from zoo.sweep.stored import child_runs, logged_spec, sweep_parents
from zoo.tracking import init_store

VIEW_TAG = "mlflow.sharedViewState."
TAGGED = {"data": "dataset", **{k: k for k in ("preset", "idm", "fdm", "processor", "scale")}}  # grid key -> tag

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]

def view_state(sweep: str, names: list[str], metrics: list[str], searched: list[str] = ()) -> dict:
    """The runs-table view of one sweep: filtered to it, metrics as columns, and what its trials vary: a grid's
    axes (grouped, by tag), or a search's keys (its params, ungrouped: every point is its own)."""
    keys = list(dict.fromkeys(k for n in names for k in trial_params(n) if k != "seed")) if not searched else []
    grouped = bool(keys)
    columns = ["attributes.`Run Name`", "attributes.`Created`", "attributes.`Duration`"]
    columns += [f"tags.`{TAGGED.get(k, f'{Tag.GRID}.{k}')}`" for k in keys]
    columns += [f"params.`{k}`" for k in searched] + ["tags.`seed`"]
    columns += [f"metrics.`{metric_key(m)}`" for m in dict.fromkeys([*metrics, "val/rec_loss"])]
    # the trials only: the parent and the pretrain run (which carries fdm=at too) stay out of the groups
    state = {"searchFilter": tag_filter({Tag.SWEEP: sweep, Tag.ROLE: Role.TRIAL}),
             "orderByKey": "attributes.start_time", "orderByAsc": True, "selectedColumns": columns}
    if grouped:
        state["groupBy"] = {"aggregateFunction": "average", "groupByKeys": [
            {"mode": "tag", "groupByData": TAGGED.get(k, f"{Tag.GRID}.{k}")} for k in keys]}
    return state

def save_view(client, parent) -> str:
    """Write the sweep's view onto its experiment; returns the view's share key (the sweep name)."""

    sweep = parent.data.tags[Tag.SWEEP]
    spec = logged_spec(client, parent.info.run_id) or {}
    names = list(child_runs(client, parent.info.run_id)["name"])
    searched = list(((spec.get("search") or {}).get("space")) or {})
    state = view_state(sweep, names, (spec.get("report") or {}).get("metrics") or [], searched)
    client.set_experiment_tag(parent.info.experiment_id, VIEW_TAG + sweep, json.dumps(state))
    return sweep

def urls(base: str, client) -> list[tuple[str, str]]:
    """(what, URL) of the latest sweep's saved view and of its trials side by side; the home page if none."""
    parents = sweep_parents(client, None)
    if not parents:
        return [("no sweep in this store yet; the UI", f"{base}/#/experiments")]
    latest = {}
    for p in parents:  # newest first: keep each sweep's latest parent
        latest.setdefault(p.data.tags[Tag.SWEEP], p)
    for p in latest.values():
        save_view(client, p)
    parent = parents[0]
    exp, sweep = parent.info.experiment_id, parent.data.tags[Tag.SWEEP]
    query = urllib.parse.urlencode({"viewStateShareKey": sweep, "workflowType": "machine_learning"})
    ids = list(child_runs(client, parent.info.run_id)["run_id"])
    compact = {"separators": (",", ":")}
    compare = urllib.parse.urlencode({"runs": json.dumps(ids, **compact), "experiments": json.dumps([exp], **compact)})
    return [(f"sweep {sweep}: trials grouped by component", f"{base}/#/experiments/{exp}/runs?{query}"),
            (f"sweep {sweep}: trials side by side", f"{base}/#/compare-runs?{compare}")]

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
    import mlflow

    from registry import ConfigError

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

