"""A run's data as training and evaluation read it: windows of cached encoder features."""
from __future__ import annotations

import numpy as np
import torch
from omegaconf import DictConfig

from zoo import cache_dir, state_root
from zoo.data import features, load_splits


class FeatureData:
    """Windows of cached encoder features: a batch is one fancy-index into the memory-mapped cache."""

    def __init__(self, cfg: DictConfig, encoder):
        self.splits = load_splits(cfg.data, frames=cfg.dims.frames, seed=cfg.seed, root=state_root())
        self.feats = features(self.splits, encoder, cache_dir("features"))
        # torch wraps the same pages (copy-on-write, so writable, and never written): one gather per batch, and
        # torch's fp16 -> fp32 conversion, which is several times faster than numpy's
        self.table = torch.from_numpy(np.load(self.feats.filename, mmap_mode="c"))

    def batch(self, split: str, idx) -> torch.Tensor:
        rows = torch.from_numpy(getattr(self.splits, split).frame_index[idx])
        return self.table.index_select(0, rows.flatten()).view(*rows.shape, *self.table.shape[1:]).float()

    def size(self, split: str) -> int:
        return len(getattr(self.splits, split))
