"""`zoo ui`: the MLflow UI on the project's store, bound to 127.0.0.1, opened on the latest sweep.

Each sweep gets a saved view of its experiment (an MLflow "shared view state", stored as the experiment tag
`mlflow.sharedViewState.<sweep>`): its trials filtered by `tags.zoo.sweep`, grouped by the components the sweep
varies (group means shown), with its report metrics as columns. The printed URLs open that view and the
side-by-side comparison of the latest sweep's trials.
"""
from __future__ import annotations

import json
import urllib.parse
import urllib.request

from zoo.store.keys import metric_key
from zoo.store.names import trial_params
from zoo.store.sweeps import child_runs, logged_spec, sweep_parents
from zoo.store.tags import Role, Tag, tag_filter

VIEW_TAG = "mlflow.sharedViewState."
TAGGED = {"data": "dataset", **{k: k for k in ("preset", "idm", "fdm", "processor", "scale")}}  # grid key -> tag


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
