"""Named fault points for the kill-and-resume tests: with ZOO_FAULT=<point> the process that reaches it is killed
hard (SIGKILL, as a crash or an OOM kill would); without it, `fault` does nothing."""
from __future__ import annotations

import os
import signal

POINTS = (
    "pretrain_before_checkpoint",  # the pretrain stage's MLflow run exists, its first checkpoint does not
    "trial_after_final_report",  # the driver has logged a trial's final result; Tune has not recorded it complete
    "checkpoint_before_latest",  # a checkpoint folder is written, the `latest` pointer not yet updated
    "metric_batch",  # the driver has logged a result's first metric batch, not yet its tags and figures
)


def fault(point: str) -> None:
    if os.environ.get("ZOO_FAULT") == point:
        os.kill(os.getpid(), signal.SIGKILL)
