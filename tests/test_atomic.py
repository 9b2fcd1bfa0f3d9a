"""Atomic writes (zoo/atomic.py): a kill or a full disk between write and rename leaves the old file whole, and the
writers built on the helper (checkpoints, owner.json, the feature cache, sweep state) leave nothing half-written."""
import errno
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from zoo import checkpoint
from zoo.atomic import atomic_write
from zoo.faults import ENOSPC, WRITE_POINT

ROOT = Path(__file__).resolve().parents[1]
OLD = "# RESULTS\n\nthe old file, whole\n" * 50


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp-" in p.name)


def test_a_write_replaces_the_file_and_leaves_no_temp(tmp_path):
    path = tmp_path / "deep" / "RESULTS.md"
    atomic_write(path, OLD)
    atomic_write(path, "new ✓")
    atomic_write(tmp_path / "b.bin", b"\x00\x01")
    assert path.read_text() == "new ✓" and (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert _leftovers(path.parent) == [] and _leftovers(tmp_path) == []


def test_a_writer_killed_between_write_and_rename_leaves_the_old_file(tmp_path):
    path = tmp_path / "RESULTS.md"
    path.write_text(OLD)
    code = f"from zoo.atomic import atomic_write; atomic_write({str(path)!r}, 'NEW ' * 100000)"
    env = {**os.environ, "ZOO_HOME": str(tmp_path), "ZOO_FAULT": WRITE_POINT, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60,
                          check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr
    assert (tmp_path / ".cache" / "faults" / WRITE_POINT).exists()  # it died at the point, after the temp was whole
    assert path.read_text() == OLD
    [temp] = _leftovers(tmp_path)  # the new text was written in full, under a name no reader opens
    assert (tmp_path / temp).stat().st_size == len("NEW ") * 100000


def test_a_full_disk_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "owner.json"
    path.write_text(OLD)
    monkeypatch.setenv("ZOO_FAULT", f"{WRITE_POINT}:{ENOSPC}")
    with pytest.raises(OSError) as raised:
        atomic_write(path, "{}")
    assert raised.value.errno == errno.ENOSPC and raised.value.filename == str(path)
    assert path.read_text() == OLD and _leftovers(tmp_path) == []


def test_a_checkpoint_on_a_full_disk_leaves_the_last_one_whole_and_no_half_folder(tmp_path, monkeypatch):
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters())
    model(torch.randn(4, 3)).sum().backward()
    opt.step()
    first = checkpoint.save(tmp_path, model, opt, 3, {"run_id": "r"})
    checkpoint.set_owner(tmp_path, "r", "sqlite:///x.db")
    monkeypatch.setenv("ZOO_FAULT", f"{WRITE_POINT}:{ENOSPC}")
    with pytest.raises(OSError):
        checkpoint.save(tmp_path, model, opt, 6, {"run_id": "r"})
    with pytest.raises(OSError):
        checkpoint.set_owner(tmp_path, "other", "sqlite:///y.db")
    monkeypatch.delenv("ZOO_FAULT")
    assert checkpoint.latest(tmp_path) == first and (tmp_path / "latest").read_text() == first.name
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith((".tmp", "step-"))) == [first.name]
    assert checkpoint.owner(tmp_path) == {"run_id": "r", "store": "sqlite:///x.db"}


class _MeanEncoder(torch.nn.Module):
    def cache_key(self):
        return "mean-v1"

    def forward(self, frames):
        return frames.float().mean(dim=(-1, -2)).unsqueeze(-1)  # (B,T,C,1): C patches of width 1


def test_a_feature_cache_on_a_full_disk_is_absent_not_half(tmp_path, monkeypatch):
    from zoo.data import features
    from zoo.data.store import write_store

    episodes = [(f"ep{i}", {"frames": np.full((5, 3, 8, 8), i, np.uint8)}) for i in range(3)]
    store = write_store(tmp_path / "store", episodes, name="t", source="test")
    monkeypatch.setenv("ZOO_FAULT", f"{WRITE_POINT}:{ENOSPC}")
    with pytest.raises(OSError):
        features(store, _MeanEncoder(), tmp_path / "cache")
    monkeypatch.delenv("ZOO_FAULT")
    assert not list((tmp_path / "cache").glob("*.npy")) and not _leftovers(tmp_path / "cache")
    feats = features(store, _MeanEncoder(), tmp_path / "cache")  # space freed: computed whole
    assert feats.shape == (15, 3, 1)
    meta = json.loads(next((tmp_path / "cache").glob("*.json")).read_text())
    assert meta["shape"] == [15, 3, 1]
