"""Data: the built-in shapes world, Push-T, readers for the user's own data, windows/splits and the feature cache.

    splits = load_splits(run.data, frames=run.dims.frames, seed=run.seed, root=state_root())  # run: load_config([...])
    feats = features(splits, encoder, cache_dir("features"))   # (num_frames, P, D) memmap
    batch = feats[splits.train.frame_index[idx]]                               # (n, T, P, D)

See README.md in this folder for the on-disk format and the config keys.
"""
from __future__ import annotations

from pathlib import Path

from zoo.data.cache import features
from zoo.data.errors import DataError, log
from zoo.data.sources import DataConfig, data_config, generate_store, ingest_store, resolve_store
from zoo.data.store import EpisodeStore, StoreWriter, open_store, write_store
from zoo.data.windows import Splits, WindowSet, make_splits, make_windows

__all__ = [
    "DataConfig",
    "DataError",
    "EpisodeStore",
    "Splits",
    "StoreWriter",
    "WindowSet",
    "data_config",
    "features",
    "generate_store",
    "ingest_store",
    "load_splits",
    "make_splits",
    "make_windows",
    "open_store",
    "resolve_store",
    "write_store",
]


def load_splits(data_cfg: DataConfig | dict, frames: int, seed: int, root: Path) -> Splits:
    """The train/val/test windows a data config (or a `data` node, typed here) describes.

    Generated sources (shapes, pusht) with data.path null are made on demand into
    <root>/.cache/data/<name>-<params hash> (once, under a file lock); readers' folders are ingested into the same
    cache keyed by their file listing; data.source=store opens a directory made by `zoo data make`.
    The split is by episode with data.split_seed (null: `seed`), so windows never straddle splits.
    """
    cfg = data_config(data_cfg)
    store = resolve_store(cfg, Path(root))
    split_seed = cfg.split_seed if cfg.split_seed is not None else seed
    counts = {"train": cfg.windows.train, "val": cfg.windows.val, "test": cfg.windows.test}
    splits = make_splits(store, frames, counts, cfg.windows.stride, split_seed, cfg.split, cfg.action)
    log.info("data: %s", splits)
    return splits
