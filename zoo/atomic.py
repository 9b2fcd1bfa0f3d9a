"""Writes that are whole or absent: every file zoo writes for a later run to read goes through here.

    atomic_write(path, text_or_bytes)      # small files: RESULTS.md, reports, tables, state and owner files
    with atomic_file(path) as tmp: ...     # a writer that needs a path (np.save, safetensors, a memmap)
    fsync_tree(folder); os.replace(...)    # a folder filled in place, then renamed whole (checkpoints, stores)

The data goes to a temporary file beside the target (the same filesystem, so the rename is atomic), is fsynced, and
only then renamed over the old file; the folder is fsynced so the rename survives a power cut. A kill or a full disk
at any point leaves the old file (or none) under the final name, never a truncated one. The fault point
`write_before_rename` (zoo/faults.py) sits between the fsync and the rename.
"""
from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from zoo.faults import WRITE_POINT, fault


def temp_beside(path: Path) -> Path:
    """A fresh hidden name in path's folder; `.tmp-` marks it as a leftover for anyone cleaning up."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(3)}")


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(folder: Path) -> None:
    """Makes a rename in folder durable; some filesystems cannot open a folder, and then there is nothing to do."""
    with contextlib.suppress(OSError):
        fsync_file(folder)


def fsync_tree(folder: Path) -> None:
    """Every file under folder, then the folders themselves: before the folder is renamed into place."""
    for root, _, files in os.walk(folder):
        for name in files:
            fsync_file(Path(root) / name)
        fsync_dir(Path(root))


def replace(tmp: Path, path: Path) -> None:
    """Rename a finished temp file (or folder) over path, durably."""
    fault(WRITE_POINT, path)
    os.replace(tmp, path)
    fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a temp path to write; on a clean exit it is fsynced and renamed to path, on an error removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_beside(path)
    try:
        yield tmp
        fsync_file(tmp)
        replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # gone already after a rename; a half-written one after an error


def atomic_write(path: str | os.PathLike, data: str | bytes) -> None:
    """Write text (UTF-8) or bytes to path, whole or not at all."""
    with atomic_file(path) as tmp, open(tmp, "wb") as f:  # f is closed before the fsync and rename
        f.write(data.encode() if isinstance(data, str) else data)
