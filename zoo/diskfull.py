"""A full disk, from any writer (the MLflow store, checkpoints, caches, Ray's and Tune's folders), ends a command with
one line naming the disk and folder; the traceback goes to a log file that line names.

Writers report a full disk differently: an OSError with errno ENOSPC (or EDQUOT), SQLite's "database or disk is
full" inside SQLAlchemy's and MLflow's exceptions, and a failed Ray task or Tune trial carries it only as text. So
the exception chain is searched, types first, then text.
"""
from __future__ import annotations

import errno
import os
import re
import shutil
import tempfile
import time
import traceback
from pathlib import Path

FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
FULL_TEXT = re.compile(r"No space left on device|Disk quota exceeded|database or disk is full")
NAMED_FILE = re.compile(r"(?:No space left on device|Disk quota exceeded)[^:'\"]*: '([^']+)'")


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
            if e.filename:
                return True, str(e.filename)
            found = True
    for e in _chain(err):
        text = str(e)
        if FULL_TEXT.search(text):
            named = NAMED_FILE.search(text)
            if named:
                return True, named.group(1)
            found = True
    return found, None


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
    again = "run with --resume" if resumable else "run it again"
    details = f"details in {log}" if log else "no room for the details either"
    return f"no space left on {folder} (the disk at {_mount(folder)}{free}): free space and {again}; {details}"
