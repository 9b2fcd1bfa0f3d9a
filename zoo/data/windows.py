"""T-frame windows over an episode store, and train/val/test splits by episode (so windows never leak)."""
from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Sequence

import numpy as np

from zoo.data.errors import DataError, log
from zoo.data.store import EpisodeStore

STATE_FIELDS_SKIP = ("frames", "actions", "action_labels")


class WindowSet:
    """N windows of T consecutive frames of one episode each.

    frame_index   int64 (N,T) rows of the store's flat frame array (and of the feature cache)
    episode       int64 (N,) the episode each window comes from
    actions       float32 (N,T-1,A) scaled to [-1,1], or None when the source has no actions
    action_labels int64 (N,T-1) direction bins, or None
    states        {name: (N,T,...)} per-frame states (agent, block, goal, ...), possibly empty
    frames(idx)   uint8 (n,T,3,H,W), read from the memory-mapped store
    features(feats, idx)  feats[frame_index[idx]]: (n,T,P,D) from the cache memmap, copying only those rows
    """

    def __init__(self, store: EpisodeStore, frame_index: np.ndarray, episode: np.ndarray, action: str | None = None,
                 name: str = "", requested: int | None = None):
        self.store, self.name = store, name
        self.frame_index = np.ascontiguousarray(frame_index, dtype=np.int64)
        assert self.frame_index.ndim == 2, "frame_index is (N,T)"
        self.episode = np.asarray(episode, dtype=np.int64)
        self.requested = requested  # the configured count (None: all)
        self.available = len(self.frame_index)  # how many windows existed before sampling
        trans = self.frame_index[:, :-1]
        space = store.action_space(action)
        self.action_space = space
        if space is not None:
            field, low, high = space
            raw = np.asarray(store.field(field)[trans], dtype=np.float32)  # (N,T-1,A)
            half = np.where(high > low, (high - low) / 2, 1.0)
            self.actions = np.clip((raw - (high + low) / 2) / half, -1.0, 1.0).astype(np.float32)
        else:
            self.actions = None
        self.action_labels = (np.asarray(store.field("action_labels")[trans], dtype=np.int64)
                              if "action_labels" in store.field_names else None)
        self.states = {k: np.asarray(store.field(k)[self.frame_index]) for k in store.field_names
                       if k not in STATE_FIELDS_SKIP and not k.startswith("actions")}

    @property
    def frames_per_window(self) -> int:
        return self.frame_index.shape[1]

    def __len__(self) -> int:
        return len(self.frame_index)

    def frames(self, idx=slice(None)) -> np.ndarray:
        """uint8 (n,T,3,H,W) for window indices idx (int array, slice, or int)."""
        fi = self.frame_index[idx]
        return np.asarray(self.store.frames[fi])

    def features(self, feats: np.ndarray, idx=slice(None)) -> np.ndarray:
        """(n,T,P,D) rows of a per-frame feature array (e.g. the cache memmap) for windows idx."""
        return np.asarray(feats[self.frame_index[idx]])

    def __repr__(self) -> str:
        extra = "" if self.requested is None or self.requested == len(self) else f", requested {self.requested}"
        return f"WindowSet({self.name or 'windows'}: {len(self)} x {self.frames_per_window} frames{extra})"


def window_starts(store: EpisodeStore, frames: int, stride: int, episodes: Sequence[int]) -> tuple[np.ndarray,
                                                                                                      np.ndarray]:
    """Flat start rows and episode ids of every window in the given episodes."""
    starts, eps = [], []
    for e in episodes:
        lo, hi = int(store.offsets[e]), int(store.offsets[e + 1])
        s = np.arange(lo, hi - frames + 1, stride, dtype=np.int64)
        starts.append(s)
        eps.append(np.full(len(s), e, np.int64))
    if not starts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(starts), np.concatenate(eps)


def make_windows(store: EpisodeStore, frames: int, stride: int = 1, episodes: Sequence[int] | None = None,
                 count: int | None = None, seed: int = 0, action: str | None = None, name: str = "") -> WindowSet:
    """`count` windows drawn without replacement (all of them, sorted, when fewer exist; a warning says so)."""
    if frames < 2:
        raise DataError(f"windows need at least 2 frames (got {frames}); raise dims.frames")
    if stride < 1:
        raise DataError(f"data.windows.stride={stride}: use 1 or more")
    episodes = list(range(store.num_episodes)) if episodes is None else list(episodes)
    starts, eps = window_starts(store, frames, stride, episodes)
    available = len(starts)
    if count is not None and len(starts) > count:
        rng = np.random.default_rng([int(seed), zlib.crc32(name.encode())])
        pick = np.sort(rng.choice(len(starts), size=count, replace=False))
        starts, eps = starts[pick], eps[pick]
    elif count is not None and len(starts) < count:
        log.warning("data: %s has %d windows of %d frames (all of them), fewer than the %d requested; "
                    "generate more or longer episodes for more", name or "split", len(starts), frames, count)
    ws = WindowSet(store, starts[:, None] + np.arange(frames), eps, action=action, name=name, requested=count)
    ws.available = available
    return ws


@dataclasses.dataclass
class Splits:
    """train/val/test windows over one store; `store` holds the flat frames, the manifest and the content hash."""

    train: WindowSet
    val: WindowSet
    test: WindowSet
    store: EpisodeStore
    frames: int
    episodes: dict[str, np.ndarray]  # the episode ids of each split

    def __iter__(self):
        return iter((("train", self.train), ("val", self.val), ("test", self.test)))

    def __repr__(self) -> str:
        return (f"Splits({self.store.name} {self.store.content_hash[:12]}: train {len(self.train)}, "
                f"val {len(self.val)}, test {len(self.test)} windows x {self.frames} frames)")


def split_episodes(num: int, weights: Sequence[float], seed: int, origin: str = "dataset") -> list[np.ndarray]:
    """Partition episode ids 0..num-1 into len(weights) groups by a seeded permutation; each non-zero weight gets
    at least one episode."""
    w = np.asarray(weights, float)
    if (w < 0).any() or w.sum() <= 0:
        raise DataError(f"data.split={list(weights)}: fractions must be >= 0 and not all 0")
    need = int((w > 0).sum())
    if num < need:
        raise DataError(f"{origin}: {num} episode(s) cannot be split by episode into {need} non-empty "
                        f"train/val/test parts; add episodes (data.episodes), or cut long videos into episodes "
                        f"(data.cut)")
    w = w / w.sum()
    counts = np.floor(w * num).astype(int)
    counts[(w > 0) & (counts == 0)] = 1
    while counts.sum() > num:  # take back from the largest
        counts[np.argmax(counts)] -= 1
    order = np.argsort(-(w * num - np.floor(w * num)))  # hand out the remainder by largest fraction
    i = 0
    while counts.sum() < num:
        if w[order[i % len(w)]] > 0:
            counts[order[i % len(w)]] += 1
        i += 1
    perm = np.random.default_rng(int(seed)).permutation(num)
    bounds = np.concatenate([[0], np.cumsum(counts)])
    return [np.sort(perm[bounds[k]:bounds[k + 1]]) for k in range(len(w))]


def make_splits(store: EpisodeStore, frames: int, counts: dict[str, int], stride: int = 1, seed: int = 0,
                fractions: Sequence[float] | None = None, action: str | None = None) -> Splits:
    """Episodes split in proportion to `fractions` (default: to the window counts), then windows per split."""
    names = ("train", "val", "test")
    if store.lengths.max() < frames:
        raise DataError(f"{store.path}: the longest episode has {store.lengths.max()} frames but windows need "
                        f"{frames} (dims.frames); make longer episodes (data.length) or use shorter windows")
    weights = list(fractions) if fractions is not None else [counts[n] for n in names]
    groups = split_episodes(store.num_episodes, weights, seed, str(store.path))
    sets = {n: make_windows(store, frames, stride, g, counts[n], seed, action, n) for n, g in zip(names, groups)}
    for n in names:
        if counts[n] and len(sets[n]) == 0:
            raise DataError(f"{store.path}: the {n} split has no window of {frames} frames (its episodes are too "
                            f"short); make longer episodes (data.length) or more of them")
    return Splits(sets["train"], sets["val"], sets["test"], store, frames, dict(zip(names, groups)))
