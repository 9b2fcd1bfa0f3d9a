"""`zoo train`: one model trained, its run in the store, its final metrics printed.

    zoo train preset=act_lam scale=cpu loss.lambda_v=0
"""
from __future__ import annotations

import json
import logging
import shlex
import sys

from omegaconf import OmegaConf

from zoo.config import load_config, resolved
from zoo.store.tags import Tag
from zoo.store.tracker import MlflowTracker
from zoo.train import TrainingDiverged, train


def main(overrides: list[str], resume: bool = False, tracking_uri: str | None = None, print_cfg: str | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    run = load_config(overrides)
    if print_cfg == "job":
        print(OmegaConf.to_yaml(resolved(run.yaml)), end="")
        return 0
    command = {Tag.COMMAND: shlex.join(["zoo", "train", *overrides, *(["--resume"] if resume else [])]),
               Tag.OVERRIDES: json.dumps(list(overrides))}
    tracker = MlflowTracker(tracking_uri or run.tracking.uri, run.tracking.experiment, tags=command)
    try:
        result = train(run, tracker, resume=resume)
    except TrainingDiverged as err:
        print(f"zoo: error: {err}", file=sys.stderr)
        return 1
    print(f"run {result.run_id} finished at step {result.step}; checkpoints in {result.run_dir}")
    for key in sorted(result.metrics):
        print(f"  {key:<28} {result.metrics[key]:.5g}")
    print(f"store: {tracker.uri}  (zoo ui, or mlflow ui --backend-store-uri {tracker.uri})")
    return 0
