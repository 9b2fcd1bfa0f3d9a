"""The frozen-encoder feature cache: one memory-mapped (num_frames, P, D) array per (dataset, encoder config).

    feats = features(splits, encoder, cache_dir)          # np.memmap, read-only
    batch = feats[splits.train.frame_index[idx]]           # (n,T,P,D): only those rows are read

File: <cache_dir>/<content_hash[:16]>-<encoder.cache_key()>-<dtype>.npy (+ .json with what it holds).
A file lock makes concurrent processes encode once (the others wait, then read); the writer fills a temp file and
renames it into place, so the final name only ever holds a complete cache; temp files of killed writers are removed
by the next writer (which holds the lock, so no live writer can own them).
"""
from __future__ import annotations

import itertools
import json
import os
import secrets
import time
from pathlib import Path

import numpy as np
import torch
from filelock import FileLock, Timeout

from zoo.atomic import atomic_write, fsync_file, replace
from zoo.data.errors import DataError, log
from zoo.data.store import EpisodeStore

STATS = {"hits": 0, "misses": 0}  # per process, for tests and benchmarks


def cache_path(store: EpisodeStore, encoder, cache_dir: Path, dtype="float16") -> Path:
    key = getattr(encoder, "cache_key", None)
    if not callable(key):
        raise DataError(f"encoder {type(encoder).__name__} has no cache_key(); a frozen encoder must name its "
                        f"config so its features can be cached")
    return Path(cache_dir) / f"{store.content_hash[:16]}-{key()}-{np.dtype(dtype).name}.npy"


def _open_complete(path: Path, num_frames: int, dtype: np.dtype) -> np.memmap | None:
    if not path.is_file():
        return None
    try:
        feats = np.load(path, mmap_mode="r")
    except (ValueError, OSError) as err:
        log.warning("feature cache %s is unreadable (%s); recomputing it", path, err)
        return None
    if feats.ndim != 3 or feats.shape[0] != num_frames or feats.dtype != dtype:
        log.warning("feature cache %s has shape %s %s, expected (%d,P,D) %s; recomputing it",
                    path, feats.shape, feats.dtype, num_frames, dtype)
        return None
    return feats


def _device(encoder, device) -> torch.device:
    if device is not None:
        return torch.device(device)
    for t in itertools.chain(encoder.parameters(), encoder.buffers()):
        return t.device
    return torch.device("cpu")


def encode_into(store: EpisodeStore, encoder, tmp: Path, dtype: np.dtype, batch_size: int, device) -> tuple:
    """Encode every frame of the store, in batches under no_grad, into a new .npy memmap at tmp."""
    from tqdm.auto import tqdm

    frames, n = store.frames, store.num_frames
    dev = _device(encoder, device)
    was_training = encoder.training
    encoder.eval()
    out = None
    try:
        with torch.no_grad(), tqdm(total=n, desc="encode", unit="frame", disable=None, leave=False) as bar:
            for lo in range(0, n, batch_size):
                hi = min(lo + batch_size, n)
                x = torch.from_numpy(np.array(frames[lo:hi])).to(dev).unsqueeze(1)  # (b,1,3,H,W), a writable copy
                f = encoder(x)
                if f.ndim != 4 or f.shape[:2] != (hi - lo, 1):
                    raise DataError(f"encoder {type(encoder).__name__} returned {tuple(f.shape)} for frames "
                                    f"{tuple(x.shape)}; it must return (B,T,P,D)")
                f = f[:, 0].float().cpu().numpy()
                if out is None:
                    out = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=(n, *f.shape[1:]))
                out[lo:hi] = f
                bar.update(hi - lo)
        out.flush()
        shape = out.shape
    finally:
        del out
        encoder.train(was_training)
    return shape


def features(splits, encoder, cache_dir: Path, dtype="float16", batch_size: int = 256, device=None,
             lock_timeout: float = -1) -> np.memmap:
    """Per-frame features (num_frames, P, D) of the store behind `splits` (a Splits or an EpisodeStore), memory-mapped
    read-only; computed once per (content hash, encoder.cache_key(), dtype) and reused by every later call."""
    store: EpisodeStore = getattr(splits, "store", splits)
    dtype = np.dtype(dtype)
    if dtype not in (np.float16, np.float32):
        raise DataError(f"feature cache dtype {dtype}: use float16 or float32")
    final = cache_path(store, encoder, cache_dir, dtype)
    hit = _open_complete(final, store.num_frames, dtype)
    if hit is not None:
        STATS["hits"] += 1
        log.info("feature cache hit: %s", final)
        return hit
    final.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(final.with_suffix(".lock")))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        log.info("feature cache: another process is encoding %s; waiting for it", final.name)
        try:
            lock.acquire(timeout=lock_timeout)
        except Timeout:
            raise DataError(f"{final}: timed out after {lock_timeout}s waiting for another process to finish "
                            f"encoding; remove {final.with_suffix('.lock')} if no such process runs") from None
    try:
        hit = _open_complete(final, store.num_frames, dtype)  # finished while we waited
        if hit is not None:
            STATS["hits"] += 1
            log.info("feature cache hit: %s (computed by another process)", final)
            return hit
        for stale in final.parent.glob(final.name + "*.tmp-*"):  # left by a killed writer
            log.info("feature cache: removing %s left by an interrupted writer", stale.name)
            stale.unlink(missing_ok=True)
        STATS["misses"] += 1
        log.info("feature cache miss: encoding %d frames of %s with %s -> %s", store.num_frames, store.name,
                 type(encoder).__name__, final)
        tmp = final.with_name(f"{final.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
        t0 = time.perf_counter()
        try:
            shape = encode_into(store, encoder, tmp, dtype, batch_size, device)
            meta = {"dataset": store.name, "store": str(store.path), "content_hash": store.content_hash,
                    "encoder": type(encoder).__name__, "cache_key": encoder.cache_key(), "dtype": dtype.name,
                    "shape": list(shape), "seconds": round(time.perf_counter() - t0, 3)}
            atomic_write(final.with_suffix(".json"), json.dumps(meta, indent=1) + "\n")  # says what the .npy holds
            fsync_file(tmp)
            replace(tmp, final)  # the complete cache appears at once
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        log.info("feature cache written: %s %s in %.1fs", final.name, tuple(shape), time.perf_counter() - t0)
        return np.load(final, mmap_mode="r")
    finally:
        lock.release()
