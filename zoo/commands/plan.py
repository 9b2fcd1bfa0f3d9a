"""`zoo plan RUN_ID_OR_CHECKPOINT`: the planning protocol (Tab. 5) on a trained model, logged to its run."""
from __future__ import annotations

import logging

from zoo.commands import close_and_print
from zoo.evaluate import load_trained
from zoo.planning.run import plan_config, planning_metrics
from zoo.store.tracker import MlflowTracker


def main(target: str, tasks: list[str] | None, episodes: int | None, tracking_uri: str | None) -> int:
    """`zoo plan RUN_ID_OR_CHECKPOINT --task ... --episodes N`: plan with a trained run, log into that run."""
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    tracker = MlflowTracker(tracking_uri)
    lam, run, state, path, run_id, device = load_trained(target, tracker, "plan")
    values = planning_metrics(lam, run, device, plan_config(run, tasks=tasks, episodes=episodes))
    tracker.metrics(values, int(state.get("step") or run.train.steps))
    return close_and_print(tracker, run_id, f"planned with {path}", values, 34)
