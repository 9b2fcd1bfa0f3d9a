"""Named fault points for the kill-and-resume tests: with ZOO_FAULT=<point> the first process that reaches it is
killed hard (SIGKILL, as a crash, an OOM kill or a preempted node would); without it, `fault` does nothing.

A point fires once per state root (a marker under .cache/faults), so a retried task or trial gets past it, as a
restarted one would after a real crash.
"""
from __future__ import annotations

import os
import signal

DRIVER_POINTS = (  # they kill `zoo sweep` itself: `--resume` continues
    "trial_after_final_report",  # the driver has logged a trial's final result; Tune has not recorded it complete
    "metric_batch",  # the driver has logged a result's first metric batch, not yet its tags and figures
)
WORKER_POINTS = (  # they kill a Ray worker: Ray retries the task, Tune the trial (max_failures), the sweep goes on
    "pretrain_before_checkpoint",  # the pretrain stage's MLflow run exists, its first checkpoint does not
    "checkpoint_before_latest",  # a checkpoint folder is written, the `latest` pointer not yet updated
    "trial_after_checkpoint",  # a trial has reported its first checkpoint to Tune
)
POINTS = DRIVER_POINTS + WORKER_POINTS


def fault(point: str) -> None:
    if os.environ.get("ZOO_FAULT") != point:
        return
    from zoo import cache_dir

    marker = cache_dir("faults", point)
    marker.parent.mkdir(parents=True, exist_ok=True)
    try:
        marker.touch(exist_ok=False)
    except FileExistsError:  # fired already: this is the retry
        return
    os.kill(os.getpid(), signal.SIGKILL)
