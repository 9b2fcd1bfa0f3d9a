"""A full disk, from any writer (the MLflow store, checkpoints, caches, Ray's and Tune's folders), ends a command with
one line naming the disk and folder; the traceback goes to a log file that line names.

Writers report a full disk differently: an OSError with errno ENOSPC (or EDQUOT), SQLite's "database or disk is
full" inside SQLAlchemy's and MLflow's exceptions, and a failed Ray task or Tune trial carries it only as text. So
the exception chain is searched, types first, then text.
"""
from __future__ import annotations

import errno
import logging
import os
import re
import shutil
import tempfile
import time
import traceback
from pathlib import Path

FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
NOTHING_TO_RESUME = "zoo: it failed before it started: run the same command again"  # an exception's note (PEP 678)
FULL_TEXT = re.compile(r"No space left on device|Disk quota exceeded|database or disk is full")
# a copy names its source, then its destination (the file on the full disk): `: 'src' -> 'dst'`
NAMED_FILE = re.compile(r"(?:No space left on device|Disk quota exceeded)[^:'\"]*: '([^']+)'(?: -> '([^']+)')?")
# Loggers that print a full disk's traceback (MLflow: every failed SQL statement with its parameters) before the
# exception reaches zoo/cli.py; Ray's and Tune's, which have no handler of their own here, reach logging.lastResort.
NOISY = ("mlflow.store.db.utils", "mlflow.tracking", "ray.tune.execution.tune_controller",
         "ray.tune.execution.experiment_state", "ray.train._internal.syncer", "ray.train._internal.storage")


def _chain(err: BaseException):
    """err and every exception behind it: __cause__, __context__, SQLAlchemy's .orig, Ray's .cause."""
    seen, todo = set(), [err]
    while todo:
        e = todo.pop()
        if not isinstance(e, BaseException) or id(e) in seen:
            continue
        seen.add(id(e))
        yield e
        todo += [e.__cause__, e.__context__, getattr(e, "orig", None), getattr(e, "cause", None)]


def full_disk(err: BaseException) -> tuple[bool, str | None]:
    """(whether err is a full disk, the file it names when one is named)."""
    found = False
    for e in _chain(err):
        if isinstance(e, OSError) and e.errno in FULL_ERRNOS:
            if e.filename2 or e.filename:
                return True, str(e.filename2 or e.filename)
            found = True
    for e in _chain(err):
        text = str(e)
        if FULL_TEXT.search(text):
            named = NAMED_FILE.search(text)
            if named:
                return True, named.group(2) or named.group(1)
            found = True
    return found, None


class _Hush(logging.Filter):
    """Keeps a full disk's log records off the terminal; they go to the details log instead."""

    def __init__(self):
        super().__init__()
        self.kept: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:
            text += "\n" + "".join(traceback.format_exception(record.exc_info[1]))
        if not FULL_TEXT.search(text):
            return True
        self.kept.append(f"{record.name} {record.levelname}: {text}")
        return False


HUSH = _Hush()


def hush_logs() -> None:
    """Install the filter on the loggers that would print a full disk's tracebacks (idempotent)."""
    for name in NOISY:  # a logger's filter sees only its own records: its children get one each
        for logger in [logging.getLogger(name), *(logging.getLogger(n) for n in list(logging.root.manager.loggerDict)
                                                  if n.startswith(name + "."))]:
            if HUSH not in logger.filters:
                logger.addFilter(HUSH)
    if logging.lastResort is not None and HUSH not in logging.lastResort.filters:
        logging.lastResort.addFilter(HUSH)


def _existing_folder(path: Path) -> Path:
    path = path.expanduser().absolute()
    while not path.is_dir() and path != path.parent:
        path = path.parent
    return path


def _mount(folder: Path) -> Path:
    while not os.path.ismount(folder) and folder != folder.parent:
        folder = folder.parent
    return folder


def _save_details(err: BaseException, command: str) -> Path | None:
    """The traceback, under the state folder when there is room, else the system's temp folder."""
    from zoo import cache_dir

    text = "".join(traceback.format_exception(err))
    if HUSH.kept:
        text += "\n\nLog records kept off the terminal:\n\n" + "\n\n".join(HUSH.kept)
    name = f"zoo-{command}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    for folder in (lambda: cache_dir("logs"), lambda: Path(tempfile.gettempdir())):
        try:
            path = folder() / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)  # a log, not state: a cut one is still worth reading
            return path
        except (OSError, ValueError):
            continue
    return None


def message(err: BaseException, command: str, fallback: Path, resumable: bool) -> str | None:
    """The one line for a full disk (None when err is something else); `fallback`: the folder to name when the
    error names no file (SQLite's does not: its store's folder)."""
    full, named = full_disk(err)
    if not full:
        return None
    folder = _existing_folder(Path(named).parent if named else fallback)
    try:
        free = f", {shutil.disk_usage(folder).free / 2**20:.0f} MiB free"
    except OSError:
        free = ""
    log = _save_details(err, command)
    resumable = resumable and NOTHING_TO_RESUME not in getattr(err, "__notes__", ())
    again = "run with --resume" if resumable else "run it again"
    details = f"details in {log}" if log else "no room for the details either"
    return f"no space left on {folder} (the disk at {_mount(folder)}{free}): free space and {again}; {details}"
