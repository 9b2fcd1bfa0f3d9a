"""Data benchmark: world-generation frames/s, and one training epoch read from the feature cache vs re-encoding.

    python benchmarks/bench_data.py [--episodes N] [--length L] [--windows N] [--frames T] [--batch B]

Defaults are read from zoo/conf/scale/cpu.yaml (episodes, length, training windows, dims.frames, batch size); the
encoder is the default patch encoder at the cpu scale: grid 8, patch 8 (64x64 frames), feat 128. Both epoch variants run in this one process on the same windows, so the
ratio is like for like. Everything is written to a temp directory that is removed at the end.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import components  # noqa: F401  (registers the encoders)
from registry import ENCODERS, Dims
from zoo import CONF_DIR
from zoo.data import features, load_splits
from zoo.data.world import WorldConfig, generate


def world_fps(variant: str, size: int, episodes: int, length: int) -> float:
    cfg = WorldConfig.from_variant(variant, image_size=size, length=length)
    t0 = time.perf_counter()
    n = sum(len(e["frames"]) for e in generate(cfg, episodes, seed=0))
    return n / (time.perf_counter() - t0)


def epoch(windows, batch: int, get) -> float:
    order = np.random.default_rng(0).permutation(len(windows))
    t0 = time.perf_counter()
    for lo in range(0, len(order), batch):
        x = get(np.sort(order[lo:lo + batch]))
        assert x.ndim == 4
    return time.perf_counter() - t0


def main() -> None:
    scale = OmegaConf.load(CONF_DIR / "scale" / "cpu.yaml")  # the defaults follow the cpu scale file
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=OmegaConf.select(scale, "data.episodes", default=300))
    ap.add_argument("--length", type=int, default=OmegaConf.select(scale, "data.length", default=32))
    ap.add_argument("--windows", type=int, default=OmegaConf.select(scale, "data.windows.train", default=4000))
    ap.add_argument("--frames", type=int, default=OmegaConf.select(scale, "dims.frames", default=8))
    ap.add_argument("--batch", type=int, default=OmegaConf.select(scale, "train.batch_size", default=16))
    ap.add_argument("--repeats", type=int, default=3, help="epochs of each kind; the best is reported")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: leave torch's default)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    print(f"world generation ({args.episodes} episodes x {args.length} frames):")
    for variant in ("clean", "nuisance"):
        for size in (32, 64):
            print(f"  {variant:9s} {size:3d}x{size:<3d} {world_fps(variant, size, args.episodes, args.length):9.0f} "
                  f"frames/s")
        print(f"  {variant:9s} 256x256 {world_fps(variant, 256, max(args.episodes // 10, 4), args.length):9.0f} "
              f"frames/s")

    dims = Dims(feat=OmegaConf.select(scale, "dims.feat", default=128), grid=OmegaConf.select(scale, "dims.grid",
                default=8), frames=args.frames)
    encoder = ENCODERS.build({"name": "patch", "patch_size": 8}, dims)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        cfg = {"source": "shapes", "image_size": 64, "episodes": args.episodes, "length": args.length,
               "windows": {"train": args.windows, "val": args.windows // 8, "test": args.windows // 8}}
        t0 = time.perf_counter()
        splits = load_splits(cfg, frames=args.frames, seed=0, root=root)
        t_make = time.perf_counter() - t0
        t0 = time.perf_counter()
        feats = features(splits, encoder, root / "features")
        t_cache = time.perf_counter() - t0
        train = splits.train
        print(f"\ncpu scale: {splits}")
        print(f"  dataset made in {t_make:.2f}s; feature cache built in {t_cache:.2f}s "
              f"({splits.store.num_frames} frames -> {tuple(feats.shape)} {feats.dtype}, "
              f"{feats.nbytes / 2**20:.0f} MiB)")

        def cached(idx):
            return torch.from_numpy(np.asarray(feats[train.frame_index[idx]], dtype=np.float32))

        def reencode(idx):
            with torch.no_grad():
                return encoder(torch.from_numpy(train.frames(idx)))

        # a warm-up batch each, then full epochs, alternating; the best of `repeats` resists a busy machine
        cached(np.arange(args.batch)), reencode(np.arange(args.batch))
        t_cached = t_encode = float("inf")
        for _ in range(args.repeats):
            t_cached = min(t_cached, epoch(train, args.batch, cached))
            t_encode = min(t_encode, epoch(train, args.batch, reencode))
        n = len(train)
        print(f"  one epoch, {n} windows x {args.frames} frames, batch {args.batch} (best of {args.repeats}):")
        print(f"    cached features  {t_cached:7.3f}s  ({n * args.frames / t_cached:9.0f} frames/s)")
        print(f"    re-encoding      {t_encode:7.3f}s  ({n * args.frames / t_encode:9.0f} frames/s)")
        print(f"    ratio            {t_encode / t_cached:7.1f}x faster from the cache")


if __name__ == "__main__":
    main()
