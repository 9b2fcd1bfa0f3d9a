"""Tune's sweep state, kept whole for --resume.

Tune copies its state files (experiment_state-*.json, the searcher's) into the sweep's folder without a rename, so a
full disk or a kill can cut one, and Tune then cannot restore the sweep: it starts the trials afresh under new ids,
which would leave the runs so far orphaned. A callback keeps the last set that reads whole in `.zoo-whole.json`
(atomically); --resume puts that set back when a file of the folder's is cut.
"""
from __future__ import annotations

import base64
import json
import pickletools
import time
from pathlib import Path

from ray.tune import Callback

from registry import ConfigError
from zoo.atomic import atomic_write

COPY = ".zoo-whole.json"  # the last whole set: {file name: its bytes, base64}
STATE_FILES = ("experiment_state-*.json", "basic-variant-state-*.json", "searcher-state-*.pkl")


def _state_files(folder: Path) -> list[Path]:
    return sorted(p for pattern in STATE_FILES for p in folder.glob(pattern) if p.is_file())


def whole(data: bytes) -> bool:
    """JSON parses; a pickle's opcodes run to its STOP, read without building any object (Tune pickles its searcher
    state into files named .json too)."""
    try:
        if not data.startswith(b"\x80"):  # every pickle protocol from 2 on opens with PROTO
            json.loads(data)
        else:
            for _ in pickletools.genops(data):
                pass
    except Exception:  # noqa: BLE001 (any failure to read it through is a cut file)
        return False
    return bool(data)


def keep(folder: Path) -> bool:
    """Copy the folder's state files, as one file, into folder/.zoo-whole.json if every one reads whole; -> whether
    it did. One file, so the copy is one moment's set whatever stops the write."""
    files = {p.name: p.read_bytes() for p in _state_files(folder)}
    if not any(name.startswith("experiment_state-") for name in files):
        return False
    if not all(whole(data) for data in files.values()):
        return False  # mid-copy, or cut: the last whole set stays
    try:
        atomic_write(folder / COPY, json.dumps({name: base64.b64encode(data).decode() for name, data in files.items()}))
    except OSError:  # a full disk: the last whole set stays, and the sweep goes on
        return False
    return True


def mend(folder: Path) -> bool:
    """Before Tune restores the sweep: if a state file is cut, put back the last whole set; -> whether it did."""
    cut = [p for p in _state_files(folder) if not whole(p.read_bytes())]
    if not cut:
        return False
    try:
        copies = {name: base64.b64decode(text) for name, text in json.loads((folder / COPY).read_text()).items()}
    except (OSError, ValueError):
        raise ConfigError(f"--resume: Tune's sweep state {cut[0]} was cut (a full disk or a kill) and no whole copy "
                          f"was kept; run the sweep again without --resume (its finished runs stay in MLflow)") from None
    for path in _state_files(folder):  # the set put back is one moment's: a later session's files go
        if path.name not in copies:
            path.unlink()
    for name, data in copies.items():
        atomic_write(folder / name, data)
    print(f"[sweep] Tune's state {cut[0].name} was cut (a full disk or a kill): resuming from its last whole copy")
    return True


class KeepStateWhole(Callback):
    """At most every `every_s`, after Tune has saved its state, keeps a whole copy of it (local storage only)."""

    def __init__(self, every_s: float = 10.0):
        self.every_s = every_s
        self._last = 0.0

    def on_step_end(self, iteration, trials, **info):
        if not trials or time.monotonic() - self._last < self.every_s:
            return
        folder = trials[0].storage.experiment_fs_path
        if "://" not in folder and keep(Path(folder)):  # until the first copy, every step tries
            self._last = time.monotonic()

    def on_experiment_end(self, trials, **info):
        if trials and "://" not in trials[0].storage.experiment_fs_path:
            keep(Path(trials[0].storage.experiment_fs_path))
