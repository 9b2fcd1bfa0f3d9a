"""Which action space of another dataset can a trained model's latent carry? The probe on it, per action space.

    python benchmarks/probe_actions.py RUN_ID [RUN_ID ...] [--data pusht] [--actions absolute delta] [--tracking-uri URI]

For each run (a 32-hex id, or a unique prefix of one in the store) and each action space of the dataset
(`data.action`), its checkpoint is probed as `eval.probe_data` probes it: the linear probe's R² beside its two
references, the re-initialised IDM's (chance) and raw Δf's (a linear readout of the feature change, not a bound on a
trained IDM). It tells an action space whose variance is mostly state (Push-T's absolute targets) from one the
latent should carry (its steps): docs/learning.md, "The Push-T column does not test the IDMs at the cpu scale".
Read-only: nothing is logged.
"""
from __future__ import annotations

import argparse

import mlflow
import torch
from probe_dims import find_run

from registry import ConfigError
from zoo.data.errors import DataError
from zoo.evaluate import load_trained, probe_on_data
from zoo.store.tracker import MlflowTracker
from zoo.store.uri import resolve_uri


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--data", default="pusht", help="the dataset config to probe on (default: pusht)")
    parser.add_argument("--actions", nargs="+", default=["absolute", "delta"], help="values of data.action")
    parser.add_argument("--tracking-uri")
    args = parser.parse_args()
    torch.set_num_threads(1)
    uri = resolve_uri(args.tracking_uri)
    client, tracker = mlflow.MlflowClient(uri), MlflowTracker(uri)
    print("| run | seed | data.action | probe/r2 | random IDM (ref) | raw Δf (ref) |")
    print("|---|---|---|---|---|---|")
    for target in args.runs:
        run = find_run(client, target)
        lam, cfg, *_ = load_trained(run.info.run_id, tracker, "eval")
        lam.eval()
        name = f"{run.data.tags.get('zoo.sweep', '?')} / {run.data.tags.get('mlflow.runName', '')}"
        for action in args.actions:
            try:
                v = probe_on_data(lam, cfg, args.data, torch.device("cpu"), [f"data.action={action}"])
            except (ConfigError, DataError) as err:  # a typo in --data or --actions: one line, not a traceback
                raise SystemExit(f"probe_actions: {err}") from None
            print(f"| {name} | {cfg.seed} | {action} | {v['probe/r2']:.3f} | {v['probe/r2_random_idm']:.3f} | "
                  f"{v['probe/r2_delta_f']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
