"""Torch threads for training processes that share one machine: its cores divided among those running now.

Two `zoo train` processes on 2 cores with torch's default (2 threads each) ran 2.5-3x slower per step than with 1
thread each: every step's threads wait on each other. With `train.threads=0` each process registers itself under
.cache/trainers and takes (cores // processes running) threads, re-read every few steps, so the second process
started beside a first makes both drop to their share, and the survivor takes the cores back when the other ends.
"""
from __future__ import annotations

import contextlib
import os

from zoo import cache_dir


def cores() -> int:
    """The cores trainers share: $ZOO_CORES if set (e.g. to leave some free), else those this process may run on."""
    if os.environ.get("ZOO_CORES", "").isdigit() and int(os.environ["ZOO_CORES"]) > 0:
        return int(os.environ["ZOO_CORES"])
    with contextlib.suppress(AttributeError):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


class CoreShare:
    """This process's registration among the machine's trainers; `threads()` is its share of the cores now."""

    def __init__(self):
        self.folder = cache_dir("trainers")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.mine = self.folder / str(os.getpid())
        self.mine.touch()

    def threads(self) -> int:
        running = 0
        for path in self.folder.iterdir():
            if not path.name.isdigit():
                continue
            if _alive(int(path.name)):
                running += 1
            else:
                path.unlink(missing_ok=True)  # a killed trainer's leftover
        return max(1, cores() // max(1, running))

    def release(self) -> None:
        self.mine.unlink(missing_ok=True)
