"""Which part of the action a trained model's latent holds: the linear probe per action dimension (issue 24).

    python benchmarks/probe_dims.py RUN_ID [RUN_ID ...] [--tracking-uri URI]

For each run (a 32-hex id, or a unique prefix of one in the store), its checkpoint's latents on the run's own test
windows are probed as `zoo eval` probes them (`linear_probe`, the same seeds and episode split), but against one
action dimension at a time, against speed and heading, and through a quadratic readout (z and z², ridge 1e-3) that
tells a part missing from the latent from a part encoded non-linearly. A probe R² near 0.5 on a 2-D action can be
both dimensions half read or one read and one absent; this tells which. Read-only: nothing is logged.
"""
from __future__ import annotations

import argparse

import mlflow
import numpy as np
import torch

from zoo.data.feature_data import FeatureData
from zoo.evaluate import load_trained
from zoo.metrics.family import infer_latents
from zoo.metrics.probe import Fit, linear_probe
from zoo.store.tracker import MlflowTracker
from zoo.store.uri import resolve_uri


def find_run(client, target: str):
    experiments = [e.experiment_id for e in client.search_experiments()]
    found = [r for r in client.search_runs(experiments, max_results=50000) if r.info.run_id.startswith(target)]
    if len(found) != 1:
        raise SystemExit(f"probe_dims: '{target}' matches {len(found)} runs in the store; give more of its id")
    return found[0]


def probe_dims(run_id: str, uri: str) -> dict[str, float]:
    tracker = MlflowTracker(uri)
    lam, cfg, *_ = load_trained(run_id, tracker, "eval")
    lam.eval()
    data = FeatureData(cfg.data, cfg.dims.frames, cfg.seed, lam.encoder)
    idx = data.spread("test", cfg.eval.windows)
    feats = data.batch("test", idx)
    with torch.no_grad():
        z = infer_latents(lam, feats).flatten(0, 1).double().numpy()
    actions = np.asarray(data.splits.test.actions[idx], dtype=np.float64).reshape(len(z), -1)
    groups = np.repeat(data.splits.test.episode[idx], feats.shape[1] - 1)

    def r2(x, y, **kw) -> float:
        return linear_probe(x, y, groups=groups, **kw)["probe/r2"]

    out = {"all dims": r2(z, actions)}  # = the run's probe/r2
    out.update({f"dim {i}": r2(z, actions[:, [i]]) for i in range(actions.shape[1])})
    out["quadratic"] = r2(np.concatenate([z, z ** 2], 1), actions, fit=Fit(ridge=1e-3))
    if actions.shape[1] == 2:
        out["speed"] = r2(z, np.linalg.norm(actions, axis=1, keepdims=True))
        angle = np.arctan2(actions[:, 1], actions[:, 0])
        out["heading (cos, sin)"] = r2(z, np.stack([np.cos(angle), np.sin(angle)], 1))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--tracking-uri")
    args = parser.parse_args()
    torch.set_num_threads(1)
    uri = resolve_uri(args.tracking_uri)
    client = mlflow.MlflowClient(uri)
    rows = []
    for target in args.runs:
        run = find_run(client, target)
        values = probe_dims(run.info.run_id, uri)
        rows.append((f"{run.data.tags.get('zoo.sweep', '?')} / {run.data.tags.get('mlflow.runName', '')}", values))
    keys = list(rows[0][1])
    print("| run | " + " | ".join(f"{k} R²" for k in keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for name, values in rows:
        print(f"| {name} | " + " | ".join(f"{values.get(k, float('nan')):.3f}" for k in keys) + " |")


if __name__ == "__main__":
    main()
