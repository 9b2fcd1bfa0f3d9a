"""Data benchmark: world-generation frames/s, and the feature cache against re-encoding (`zoo bench sweep`'s).

    python benchmarks/bench_data.py [--episodes N] [--length L] [--repeats R]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from zoo import CONF_DIR
from zoo.bench.sweep import cache_epochs
from zoo.data.world import WorldConfig, generate


def world_fps(variant: str, size: int, episodes: int, length: int) -> float:
    cfg = WorldConfig.from_variant(variant, image_size=size, length=length)
    t0 = time.perf_counter()
    n = sum(len(e["frames"]) for e in generate(cfg, episodes, seed=0))
    return n / (time.perf_counter() - t0)


def main() -> None:
    scale = OmegaConf.load(CONF_DIR / "scale" / "cpu.yaml")  # the defaults follow the cpu scale file
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=OmegaConf.select(scale, "data.episodes", default=300))
    ap.add_argument("--length", type=int, default=OmegaConf.select(scale, "data.length", default=32))
    ap.add_argument("--repeats", type=int, default=3, help="cache epochs of each kind; the best is reported")
    args = ap.parse_args()

    print(f"world generation ({args.episodes} episodes x {args.length} frames):")
    for variant in ("clean", "nuisance"):
        for size in (32, 64):
            print(f"  {variant:9s} {size:3d}x{size:<3d} {world_fps(variant, size, args.episodes, args.length):9.0f} "
                  f"frames/s")
        print(f"  {variant:9s} 256x256 {world_fps(variant, 256, max(args.episodes // 10, 4), args.length):9.0f} "
              f"frames/s")
    epochs = cache_epochs(args.repeats)
    frames = epochs.pop("frames")
    print(f"\none training epoch at scale=cpu ({frames:.0f} frames, 1 thread, best of {args.repeats}):")
    for name, seconds in epochs.items():
        print(f"  {name:<28} {seconds:7.3f}s  {frames / seconds:9.0f} frames/s  "
              f"{epochs['re-encoding'] / seconds:5.1f}x re-encoding")


if __name__ == "__main__":
    main()
