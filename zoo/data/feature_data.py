"""A run's data as training and evaluation read it: windows of cached encoder features."""
from __future__ import annotations

import numpy as np
import torch

from zoo import cache_dir, state_root
from zoo.data import DataConfig, features, load_splits


class FeatureData:
    """Windows of cached encoder features: a batch is one fancy-index into the memory-mapped cache."""

    def __init__(self, data: DataConfig, frames: int, seed: int, encoder):
        """`data`: the run's typed data config; `frames`: frames per window; `seed`: the run's (the splits' windows)."""
        self.splits = load_splits(data, frames=frames, seed=seed, root=state_root())
        self.feats = features(self.splits, encoder, cache_dir("features"))
        # torch wraps the same pages (copy-on-write, so writable, and never written): one gather per batch, and
        # torch's fp16 -> fp32 conversion, which is several times faster than numpy's
        self.table = torch.from_numpy(np.load(self.feats.filename, mmap_mode="c"))

    def batch(self, split: str, idx) -> torch.Tensor:
        rows = torch.from_numpy(getattr(self.splits, split).frame_index[idx])
        return self.table.index_select(0, rows.flatten()).view(*rows.shape, *self.table.shape[1:]).float()

    def size(self, split: str) -> int:
        return len(getattr(self.splits, split))

    def spread(self, split: str, n: int) -> np.ndarray:
        """min(n, size) window indices evenly spaced over the split. Its windows are sorted by episode, so the first
        n would come from a few episodes (100 of the cpu scale's 1000 test windows: 8 of its 80 episodes)."""
        size = self.size(split)
        return np.arange(size) if n >= size else np.linspace(0, size - 1, n).round().astype(int)
