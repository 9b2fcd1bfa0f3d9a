"""Named fault points for the kill-and-resume tests: with ZOO_FAULT=<point> the first process that reaches it is
killed hard (SIGKILL, as a crash, an OOM kill or a preempted node would); without it, `fault` does nothing.
ZOO_FAULT=<point>,<point>,... arms several at once (one sweep that loses a worker at each).

A point fires once per state root (a marker under .cache/faults), so a retried task or trial gets past it, as a
restarted one would after a real crash.

ZOO_FAULT=<point>:enospc raises the OSError a full disk raises (errno ENOSPC) there instead, every time it is reached:
a full disk stays full until someone frees it (here: runs without ZOO_FAULT).
"""
from __future__ import annotations

import errno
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
WRITE_POINT = "write_before_rename"  # any atomic write (zoo/atomic.py): the temp file is whole, not yet renamed
ENOSPC = "enospc"


def fault(point: str, path=None) -> None:
    """`path`: the file being written, named by an injected ENOSPC as a real one names it."""
    wanted = os.environ.get("ZOO_FAULT", "").split(",")
    if f"{point}:{ENOSPC}" in wanted:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC) + " (ZOO_FAULT)", None if path is None else str(path))
    if point not in wanted:
        return
    from zoo import cache_dir

    marker = cache_dir("faults", point)
    marker.parent.mkdir(parents=True, exist_ok=True)
    try:
        marker.touch(exist_ok=False)
    except FileExistsError:  # fired already: this is the retry
        return
    os.kill(os.getpid(), signal.SIGKILL)
