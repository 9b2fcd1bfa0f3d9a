"""The feature cache: one encoding pass across processes, reuse after a restart, no half-written cache is ever read."""
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from zoo.data import features, load_splits
from zoo.data.cache import STATS, cache_path

ROOT = Path(__file__).resolve().parents[1]

ENCODER = '''
import os, sys, time, json
import numpy as np, torch
sys.path.insert(0, {root!r})
from zoo.data import features, open_store

class CountingEncoder(torch.nn.Module):
    """Mean colour of 4 patches per frame; appends one line per forward call to a counter file."""
    def __init__(self, counter, delay, marker=None):
        super().__init__()
        self.counter, self.delay, self.marker = counter, delay, marker
    def cache_key(self):
        return "counting-v1"
    def forward(self, frames):
        with open(self.counter, "a") as fh:
            fh.write(f"{{os.getpid()}}\\n")
        if self.marker:
            open(self.marker, "w").close()
        time.sleep(self.delay)
        B, T, C, H, W = frames.shape
        x = frames.float().reshape(B, T, C, 2, H // 2, 2, W // 2).mean(dim=(4, 6))  # (B,T,C,2,2)
        return x.permute(0, 1, 3, 4, 2).reshape(B, T, 4, C)
'''

WORKER = ENCODER + '''
import logging
logging.basicConfig(level=logging.INFO, stream=sys.stderr)
a = json.loads(sys.argv[1])
enc = CountingEncoder(a["counter"], a["delay"], a.get("marker"))
os.makedirs(a["arrived"], exist_ok=True)
open(os.path.join(a["arrived"], str(os.getpid())), "w").close()
first = enc.forward
def forward(frames):  # the first call waits until every process has arrived, so they really overlap
    deadline = time.time() + 30
    while len(os.listdir(a["arrived"])) < a["expect"] and time.time() < deadline:
        time.sleep(0.02)
    enc.forward = first
    return first(frames)
enc.forward = forward
feats = features(open_store(a["store"]), enc, a["cache"], batch_size=a["batch"])
from zoo.data.cache import STATS
json.dump({{"sum": float(np.asarray(feats, np.float64).sum()), "shape": list(feats.shape), **STATS}},
          open(a["out"], "w"))
'''


@pytest.fixture
def store(tmp_path):
    cfg = {"source": "shapes", "episodes": 6, "length": 8, "image_size": 32,
           "windows": {"train": 8, "val": 4, "test": 4}}
    return load_splits(cfg, frames=4, seed=0, root=tmp_path).store


@pytest.fixture
def worker(tmp_path):
    path = tmp_path / "worker.py"
    path.write_text(WORKER.format(root=str(ROOT)))
    return path


def spawn(worker, store, cache, counter, out, delay=0.0, batch=16, marker=None, expect=1):
    arg = {"store": str(store.path), "cache": str(cache), "counter": str(counter), "delay": delay, "batch": batch,
           "out": str(out), "marker": str(marker) if marker else None, "expect": expect,
           "arrived": str(Path(out).parent / f"arrived-{expect}")}
    return subprocess.Popen([sys.executable, str(worker), json.dumps(arg)], env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stderr=subprocess.PIPE)


def calls(counter: Path) -> int:
    return len(counter.read_text().splitlines()) if counter.exists() else 0


def counting_encoder(tmp_path, delay=0.0):
    ns = {}
    exec(ENCODER.format(root=str(ROOT)), ns)  # noqa: S102  (the same encoder source the worker processes run)
    return ns["CountingEncoder"](str(tmp_path / "inproc.count"), delay)


def test_two_processes_encode_once_and_a_restart_reuses(tmp_path, store, worker):
    cache, counter = tmp_path / "features", tmp_path / "calls.count"
    batch = 16
    passes = -(-store.num_frames // batch)  # forward calls of one encoding pass
    procs = [spawn(worker, store, cache, counter, tmp_path / f"out{i}.json", delay=0.05, batch=batch, expect=2)
             for i in range(2)]
    logs = []
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err.decode()
        logs.append(err.decode())
    assert calls(counter) == passes  # exactly one encoding pass between the two processes
    assert any("computed by another process" in text for text in logs)  # one waited on the lock, then read
    outs = [json.loads((tmp_path / f"out{i}.json").read_text()) for i in range(2)]
    assert outs[0]["sum"] == outs[1]["sum"] and outs[0]["shape"] == [store.num_frames, 4, 3]
    assert sorted(o["misses"] for o in outs) == [0, 1] and sorted(o["hits"] for o in outs) == [0, 1]
    # a restart (a new process) reuses the cache
    p = spawn(worker, store, cache, counter, tmp_path / "out2.json", batch=batch)
    assert p.wait(timeout=60) == 0
    assert calls(counter) == passes
    assert json.loads((tmp_path / "out2.json").read_text())["hits"] == 1


def test_hit_and_miss_are_logged_and_features_are_right(tmp_path, store, caplog):
    enc = counting_encoder(tmp_path)
    with caplog.at_level(logging.INFO, logger="zoo.data"):
        feats = features(store, enc, tmp_path / "f", dtype="float32", batch_size=10)
        again = features(store, enc, tmp_path / "f", dtype="float32")
    text = caplog.text
    assert "feature cache miss" in text and "feature cache hit" in text
    assert isinstance(feats, np.memmap) and not feats.flags.writeable
    frames = torch.from_numpy(np.array(store.frames[:5]))[:, None]
    np.testing.assert_allclose(feats[:5], enc(frames)[:, 0].numpy(), rtol=1e-6)
    np.testing.assert_array_equal(feats, again)
    assert calls(Path(enc.counter)) == -(-store.num_frames // 10) + 1  # one pass, plus the check above


def test_float16_and_per_dtype_files(tmp_path, store):
    enc = counting_encoder(tmp_path)
    f16 = features(store, enc, tmp_path / "f")
    f32 = features(store, enc, tmp_path / "f", dtype="float32")
    assert f16.dtype == np.float16 and f32.dtype == np.float32
    np.testing.assert_allclose(f16.astype(np.float32), f32, rtol=1e-3, atol=1e-2)
    assert cache_path(store, enc, tmp_path / "f", "float16") != cache_path(store, enc, tmp_path / "f", "float32")


def test_killed_writer_leaves_no_cache_a_reader_would_take(tmp_path, store, worker):
    cache, counter, marker = tmp_path / "features", tmp_path / "calls.count", tmp_path / "started"
    p = spawn(worker, store, cache, counter, tmp_path / "out.json", delay=0.3, batch=4, marker=marker)
    deadline = time.time() + 60
    while calls(counter) < 3 and time.time() < deadline:  # a few batches in: the temp file exists
        time.sleep(0.05)
    assert calls(counter) >= 3, "worker never started encoding"
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    final = cache_path(store, counting_encoder(tmp_path), cache)
    assert not final.exists()
    assert list(cache.glob(final.name + ".tmp-*")), "the killed writer's temp file should be there"
    # a later reader computes a complete cache (it does not take the partial one) and removes the leftovers
    STATS["misses"] = 0
    enc = counting_encoder(tmp_path)
    feats = features(store, enc, cache, batch_size=1000)
    assert STATS["misses"] == 1 and calls(Path(enc.counter)) == 1
    assert feats.shape[0] == store.num_frames and np.isfinite(feats).all() and np.abs(feats[-1]).sum() > 0
    assert not list(cache.glob(final.name + ".tmp-*"))


def test_window_indexing_reads_cached_rows(tmp_path):
    cfg = {"source": "shapes", "episodes": 6, "length": 8, "image_size": 32,
           "windows": {"train": 8, "val": 4, "test": 4}}
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    enc = counting_encoder(tmp_path)
    feats = features(splits, enc, tmp_path / "f", dtype="float32")
    idx = np.array([0, 3, 5])
    batch = splits.train.features(feats, idx)
    assert batch.shape == (3, 4, 4, 3)
    direct = enc(torch.from_numpy(splits.train.frames(idx)))
    np.testing.assert_allclose(batch, direct.numpy(), rtol=1e-6)


def test_changed_dataset_gets_its_own_cache(tmp_path, store):
    enc = counting_encoder(tmp_path)
    features(store, enc, tmp_path / "f")
    other = load_splits({"source": "shapes", "episodes": 6, "length": 8, "image_size": 32, "seed": 1,
                         "windows": {"train": 8, "val": 4, "test": 4}}, frames=4, seed=0, root=tmp_path).store
    assert other.content_hash != store.content_hash
    features(other, enc, tmp_path / "f")
    assert len(list((tmp_path / "f").glob("*.npy"))) == 2


def test_patch_encoder_default(tmp_path):
    """The project's default encoder through the cache, at the tiny scale (grid 4, patch 8 -> 32x32)."""
    import components  # noqa: F401
    from registry import ENCODERS, Dims

    cfg = {"source": "shapes", "episodes": 4, "length": 6, "image_size": 32,
           "windows": {"train": 4, "val": 2, "test": 2}}
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    enc = ENCODERS.build({"name": "patch", "patch_size": 8}, Dims(feat=32, state=16, latent=16, grid=4, frames=4))
    feats = features(splits, enc, tmp_path / "f")
    assert feats.shape == (splits.store.num_frames, 16, 32)
    np.testing.assert_allclose(splits.train.features(feats, [0]).astype(np.float32),
                               enc(torch.from_numpy(splits.train.frames([0]))).numpy(), rtol=1e-2, atol=1e-2)
