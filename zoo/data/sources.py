"""From a `data` config node to an episode store: generate (shapes, pusht), ingest (readers) or open (store)."""
from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from filelock import FileLock
from omegaconf import DictConfig, OmegaConf

from zoo.data.errors import DataError, log
from zoo.data.remote import is_uri, localize
from zoo.data.store import EpisodeStore, StoreWriter, clean_temp, is_store, open_store

GENERATORS = ("shapes", "pusht")
SOURCES = (*GENERATORS, "videos", "images", "episodes", "lerobot", "store")


@dataclasses.dataclass
class WindowsConfig:
    train: int = 8000
    val: int = 1000
    test: int = 1000
    stride: int = 1


@dataclasses.dataclass
class KnobsConfig:
    """Nuisance knobs of the shapes world; null = the variant's value."""

    distractors: int | None = None
    texture: float | None = None
    color_drift: float | None = None
    flicker: float | None = None
    jitter: float | None = None


@dataclasses.dataclass
class KeysConfig:
    frames: str = "frames"
    actions: str | None = "actions"


@dataclasses.dataclass
class DataConfig:
    name: str | None = None  # names the dataset and its cache directory; null = the source
    source: str = "shapes"  # shapes | pusht | videos | images | episodes | lerobot | store
    path: str | None = None  # generators: null = generate on demand into <root>/.cache/data; readers: the input
    seed: int = 0  # generation seed: the dataset's content
    episodes: int = 300  # generators
    length: int = 32  # generators: frames per episode
    image_size: int | None = 64  # square frames; null keeps a reader's native size
    variant: str = "clean"  # shapes: clean | mild | medium | strong | nuisance
    knobs: KnobsConfig = dataclasses.field(default_factory=KnobsConfig)
    action_mode: str = "continuous"  # shapes: continuous | discrete
    action: str | None = None  # which action space the windows expose (pusht: absolute | delta); null = default
    windows: WindowsConfig = dataclasses.field(default_factory=WindowsConfig)
    split: list[float] | None = None  # episode fractions train/val/test; null = in proportion to window counts
    split_seed: int | None = 0  # fixed split for every trial; null = the trial seed
    crop: str = "center"  # readers: center (crop the central square, then resize) | resize (stretch)
    every: int = 1  # videos: keep every k-th frame
    cut: int | None = None  # readers: cut longer episodes into consecutive episodes of this many frames
    limit: int | None = None  # readers: read at most this many episodes
    keys: KeysConfig = dataclasses.field(default_factory=KeysConfig)  # episodes: array names in each file
    action_range: list[Any] | None = None  # readers: [low, high] (scalars or per-dim); null = the data's min..max
    camera: str | None = None  # lerobot: the video/image feature (null = the first)
    verify: bool = True  # hash every file of an existing store against its manifest when opening it
    cache_dir: str | None = None  # where on-demand datasets go; null = <root>/.cache/data


def data_config(node: Any) -> DataConfig:
    """The typed config of a `data` node; an unknown key or wrong type names its key path."""
    from registry import typed_config

    if isinstance(node, DataConfig):
        return node
    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=True)
    cfg = typed_config(DataConfig, node, "data")
    if cfg.source not in SOURCES:
        from registry import closest

        raise DataError(f"data.source={cfg.source!r}: unknown source; {closest(cfg.source, SOURCES)}")
    cfg.name = cfg.name or cfg.source
    return cfg


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]


# -------------------------------------------------------------------------------------------------------- generators
def generator(cfg: DataConfig) -> tuple[dict, Callable[[], Iterator[dict]], dict, str]:
    """(params, episode iterator factory, action spaces, default action) for a generated source."""
    if cfg.source == "shapes":
        from zoo.data import world

        knobs = dataclasses.asdict(cfg.knobs)
        wcfg = world.WorldConfig.from_variant(cfg.variant, image_size=cfg.image_size or 64, length=cfg.length,
                                              action_mode=cfg.action_mode, **knobs)
        params = {"source": "shapes", "version": world.VERSION, "episodes": cfg.episodes, "seed": cfg.seed,
                  "variant": cfg.variant, "world": dataclasses.asdict(wcfg)}
        return params, lambda: world.generate(wcfg, cfg.episodes, cfg.seed), world.ACTION_SPACES, "velocity"
    if cfg.source == "pusht":
        from zoo.data import pusht

        pcfg = pusht.PushTConfig(image_size=cfg.image_size or 64, length=cfg.length)
        params = {"source": "pusht", "version": pusht.VERSION, "episodes": cfg.episodes, "seed": cfg.seed,
                  "pusht": dataclasses.asdict(pcfg)}
        return params, lambda: pusht.generate(pcfg, cfg.episodes, cfg.seed), pusht.action_spaces(pcfg), "absolute"
    raise DataError(f"data.source={cfg.source!r} is not generated; use one of {', '.join(GENERATORS)}")


def generate_store(cfg: DataConfig, out: Path, progress: bool | None = None, overwrite: bool = False) -> EpisodeStore:
    """Generate cfg.episodes episodes into `out` (atomic), with a progress bar."""
    from tqdm.auto import tqdm

    if cfg.episodes < 1:
        raise DataError(f"data.episodes={cfg.episodes}: generate at least 1 episode")
    params, make, spaces, default = generator(cfg)
    disable = None if progress is None else not progress
    with StoreWriter(out, name=cfg.name, source=cfg.source, params=params, actions=spaces, default_action=default,
                     overwrite=overwrite) as writer, \
            tqdm(total=cfg.episodes, desc=f"make {cfg.name}", unit="episode", disable=disable) as bar:
        for i, episode in enumerate(make()):
            writer.add(episode, f"{cfg.source} episode {i}")
            bar.update(1)
        return writer.close()


# ----------------------------------------------------------------------------------------------------------- readers
def reader(cfg: DataConfig):
    from zoo.data.readers import READERS

    return READERS[cfg.source](cfg.path, cfg.image_size, cfg.crop, every=cfg.every,
                               keys=dataclasses.asdict(cfg.keys), action_range=cfg.action_range, camera=cfg.camera)


def _cut(episode: dict, cut: int | None) -> Iterator[tuple[int, dict]]:
    L = len(episode["frames"])
    if not cut or L <= cut:
        yield 0, episode
        return
    for k, lo in enumerate(range(0, L, cut)):
        hi = min(lo + cut, L)
        if hi - lo < 2:
            break
        piece = {key: v[lo:hi].copy() for key, v in episode.items()}
        for key, v in piece.items():  # the piece's last frame has no transition inside the piece
            if key == "actions":
                v[-1] = 0
            elif key == "action_labels":
                v[-1] = -1
        yield k, piece


def ingest_store(cfg: DataConfig, out: Path, src=None, progress: bool | None = None,
                 overwrite: bool = False) -> EpisodeStore:
    """Read the source folder into a store at `out` (atomic)."""
    from tqdm.auto import tqdm

    src = src or reader(cfg)
    with StoreWriter(out, name=cfg.name, source=f"{cfg.source}:{src.root}", params=ingest_params(cfg, src),
                     overwrite=overwrite) as writer, \
            tqdm(total=len(getattr(src, "groups", src.files)) if cfg.source in ("videos", "images", "episodes")
                 else None, desc=f"read {cfg.name}", unit="episode",
                 disable=None if progress is None else not progress) as bar:
        for n, (origin, episode) in enumerate(src.episodes(), start=1):
            for k, piece in _cut(episode, cfg.cut):
                writer.add(piece, origin if k == 0 else f"{origin} [part {k}]")
            bar.update(1)
            if cfg.limit and n >= cfg.limit:
                break
        writer.actions = src.action_spaces()
        writer.default_action = next(iter(writer.actions), None)
        writer.meta["fps"] = src.fps
        return writer.close()


def ingest_params(cfg: DataConfig, src) -> dict:
    return {"reader": src.fingerprint(), "image_size": cfg.image_size, "crop": cfg.crop, "every": cfg.every,
            "cut": cfg.cut, "limit": cfg.limit, "keys": dataclasses.asdict(cfg.keys),
            "action_range": cfg.action_range, "camera": cfg.camera, "version": 1}


# ------------------------------------------------------------------------------------------------------ the resolver
def build_locked(out: Path, build: Callable[[Path], EpisodeStore], verify: bool) -> EpisodeStore:
    """Open `out` if it is a store, else build it under a file lock (two trials needing it build it once)."""
    out = Path(out)
    if is_store(out):
        return open_store(out, verify=verify)
    out.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(out.parent / f".{out.name}.lock")):
        if is_store(out):
            return open_store(out, verify=verify)
        if out.exists():
            raise DataError(f"{out}: exists but is not a zoo episode store (no manifest.json); remove it or point "
                            f"data.path elsewhere")
        clean_temp(out)  # a killed builder's leftovers
        return build(out)


def resolve_store(cfg: DataConfig, root: Path) -> EpisodeStore:
    cache = Path(cfg.cache_dir) if cfg.cache_dir else Path(root) / ".cache" / "data"
    if cfg.source == "store" and not cfg.path:
        raise DataError("data.source=store needs data.path (a directory made by `zoo data make`)")
    if is_uri(cfg.path):  # a folder on another filesystem: this node's copy stands in for it
        local = localize(cfg.path, cache, store=cfg.source in ("store", *GENERATORS))
        cfg = dataclasses.replace(cfg, path=str(local))
    if cfg.source == "store":
        return open_store(Path(cfg.path), verify=cfg.verify)
    if cfg.source in GENERATORS:
        params = generator(cfg)[0]
        out = Path(cfg.path) if cfg.path else cache / f"{cfg.name}-{_digest(params)}"
        if cfg.path and is_store(out):
            store = open_store(out, verify=cfg.verify)
            if store.manifest.get("params") != json.loads(json.dumps(params, default=str)):
                log.warning("data: %s was made with other parameters than data.* asks for; using it as it is "
                            "(set data.path=null to generate a matching dataset)", out)
            return store
        log.debug("data: %s -> %s", cfg.name, out)
        return build_locked(out, lambda o: _logged(generate_store(cfg, o)), cfg.verify)
    src = reader(cfg)
    out = cache / f"{cfg.name}-{_digest(ingest_params(cfg, src))}"
    return build_locked(out, lambda o: _logged(ingest_store(cfg, o, src)), cfg.verify)


def _logged(store: EpisodeStore) -> EpisodeStore:
    log.info("data: made %s (%d episodes, %d frames) in %s", store.name, store.num_episodes, store.num_frames,
             store.path)
    return store
