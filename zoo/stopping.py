"""SIGTERM (`kill PID`, a scheduler's stop) takes Ctrl-C's path, so a stopped run or sweep is recorded KILLED with the
command that resumes it, not left RUNNING in MLflow."""
from __future__ import annotations

import signal


def sigterm_as_ctrl_c() -> None:
    """Install in the main thread; `ray.init` installs its own SIGTERM handler, so a sweep installs this after it."""
    signal.signal(signal.SIGTERM, _as_ctrl_c)


def _as_ctrl_c(signum, frame) -> None:
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):  # Tune's while a sweep runs (stop the trials, save its state), else KeyboardInterrupt
        handler(signal.SIGINT, frame)
    else:  # SIGINT ignored, as in a background job: SIGTERM must still stop
        raise KeyboardInterrupt
