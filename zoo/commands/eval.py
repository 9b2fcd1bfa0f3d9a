"""`zoo eval RUN_ID_OR_CHECKPOINT [--metrics ...]`: the paper's metrics on a trained model, logged to its run."""
from __future__ import annotations

import logging

from zoo.commands import close_and_print
from zoo.data.feature_data import FeatureData
from zoo.evaluate import final_metrics, load_trained
from zoo.metrics import family_config
from zoo.store.tracker import MlflowTracker


def main(target: str, metrics: list[str] | None, tracking_uri: str | None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    for name in metrics or ():
        family_config(name)  # an unknown family: did-you-mean, before the model loads
    tracker = MlflowTracker(tracking_uri)
    lam, run, _, path, run_id, device = load_trained(target, tracker, "eval")
    if metrics:
        run = run.with_metrics(metrics)
    values = final_metrics(lam, FeatureData(run.data, run.dims.frames, run.seed, lam.encoder), run, device, tracker)
    return close_and_print(tracker, run_id, f"evaluated {path}", values, 28)
