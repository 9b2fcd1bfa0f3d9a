"""The on-disk episode store (README.md in this folder): one memory-mappable .npy per field plus an episode index.

DIR/manifest.json   name, source, params, counts, resolution, fields (shape, dtype, sha256), action spaces,
                    content_hash
DIR/episodes.npy    int64 (E+1,) offsets: episode e is rows offsets[e]:offsets[e+1] of every field
DIR/frames.npy      uint8 (N,3,H,W), channel-first so a window index gives (n,T,3,H,W) directly
DIR/<field>.npy     (N,...) per-frame arrays: actions, action_labels, agent, block, goal, ...

Per-frame convention: actions[i] is the action taken at frame i (it leads to frame i+1); the last frame of an episode
has no action, its row is padding (0, or -1 for integer labels) and is never read by a window.
"""
from __future__ import annotations

import datetime
import hashlib
import json
import os
import re
import secrets
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Self

import numpy as np

from zoo.atomic import fsync_tree, replace
from zoo.data.errors import DataError, log

FORMAT = "zoo-episodes/1"
MANIFEST = "manifest.json"
INDEX = "episodes.npy"
_HEADER_BYTES = 256  # fixed .npy header size so the shape can be rewritten once the row count is known
_FIELD_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


# ----------------------------------------------------------------------------------------------------------- writing
class _NpyAppender:
    """A .npy file written row block by row block; the header is rewritten with the final shape on close."""

    def __init__(self, path: Path, dtype: np.dtype, trailing: tuple[int, ...]):
        self.path, self.dtype, self.trailing = path, np.dtype(dtype), tuple(int(s) for s in trailing)
        self.rows = 0
        self.sha = hashlib.sha256()
        self.fh = open(path, "wb")  # noqa: SIM115  (held open across appends; closed in close/abort)
        self.fh.write(self._header(0))

    def _header(self, rows: int) -> bytes:
        spec = {"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
                "shape": (rows, *self.trailing)}
        text = repr(spec).encode("latin1")
        pad = _HEADER_BYTES - 10 - len(text) - 1
        assert pad >= 0, "npy header overflow"
        return b"\x93NUMPY\x01\x00" + (_HEADER_BYTES - 10).to_bytes(2, "little") + text + b" " * pad + b"\n"

    def append(self, block: np.ndarray) -> None:
        data = np.ascontiguousarray(block, dtype=self.dtype)
        raw = data.tobytes()
        self.sha.update(raw)
        self.fh.write(raw)
        self.rows += len(data)

    def close(self) -> dict:
        self.fh.seek(0)
        self.fh.write(self._header(self.rows))
        self.fh.close()
        return {"file": self.path.name, "shape": [self.rows, *self.trailing], "dtype": self.dtype.str,
                "sha256": self.sha.hexdigest()}

    def abort(self) -> None:
        if not self.fh.closed:
            self.fh.close()


def content_hash(fields: dict[str, dict], index_sha: str, actions: dict) -> str:
    """The dataset's identity: field contents, episode boundaries and action spaces (not names, paths or dates)."""
    spec = {"fields": {k: {"shape": v["shape"], "dtype": v["dtype"], "sha256": v["sha256"]} for k, v in fields.items()},
            "episodes": index_sha, "actions": actions}
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def temp_sibling(out: Path) -> Path:
    return out.parent / f".{out.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"


class StoreWriter:
    """Streams episodes into a temp directory beside `out`; `close()` renames it into place, atomically.

    Used as a context manager, an exception anywhere removes the temp directory: nothing half-written is left.
    """

    def __init__(self, out: Path, *, name: str, source: str, params: dict | None = None,
                 actions: dict[str, dict] | None = None, default_action: str | None = None, fps: float | None = None,
                 overwrite: bool = False):
        self.out = Path(out)
        if self.out.exists() and not overwrite:
            raise DataError(f"{self.out}: already exists; pass --force (or overwrite=True) to replace it, "
                            f"or choose another --out")
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = temp_sibling(self.out)
        self.tmp.mkdir()
        self.meta = {"name": name, "source": source, "params": params or {}, "fps": fps}
        self.actions = actions or {}
        self.default_action = default_action if default_action is not None else next(iter(self.actions), None)
        self.overwrite = overwrite
        self.fields: dict[str, _NpyAppender] = {}
        self.offsets = [0]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def add(self, episode: dict[str, np.ndarray], origin: str = "episode") -> None:
        """One episode: a dict of per-frame arrays with the same first dimension; `frames` is uint8 (L,3,H,W)."""
        if "frames" not in episode:
            raise DataError(f"{origin}: episode has no 'frames' array; pass frames as uint8 (L,3,H,W)")
        length = len(episode["frames"])
        if length == 0:
            raise DataError(f"{origin}: episode has no frames; remove the empty episode")
        frames = episode["frames"]
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[1] != 3:
            raise DataError(f"{origin}: frames must be uint8 (L,3,H,W), got {frames.dtype} {tuple(frames.shape)}; "
                            f"convert the frames to RGB uint8")
        for key, arr in episode.items():
            if not _FIELD_NAME.match(key):
                raise DataError(f"{origin}: field name '{key}' is not a plain name; rename it to letters, digits, _")
            if len(arr) != length:
                raise DataError(f"{origin}: field '{key}' has {len(arr)} rows but the episode has {length} frames; "
                                f"store one row per frame")
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr[:-1] if key.startswith("action") else arr)):
                raise DataError(f"{origin}: field '{key}' contains NaN or inf; fix or drop those steps")
        if not self.fields:
            for key, arr in episode.items():
                self.fields[key] = _NpyAppender(self.tmp / f"{key}.npy", arr.dtype, arr.shape[1:])
            self._check_actions(episode, origin)
        else:
            if set(episode) != set(self.fields):
                raise DataError(f"{origin}: fields {sorted(episode)} differ from the first episode's "
                                f"{sorted(self.fields)}; give every episode the same arrays")
            for key, arr in episode.items():
                app = self.fields[key]
                if tuple(arr.shape[1:]) != app.trailing:
                    what = "frames of mixed sizes" if key == "frames" else f"field '{key}' changes shape"
                    raise DataError(f"{origin}: {what}: {tuple(arr.shape[1:])} vs {app.trailing} in earlier "
                                    f"episodes; resize to one resolution (data.image_size) or fix the file")
            self._check_actions(episode, origin)
        for key, arr in episode.items():
            self.fields[key].append(arr)
        self.offsets.append(self.offsets[-1] + length)

    def _check_actions(self, episode: dict, origin: str) -> None:
        for space_name, space in self.actions.items():
            field = space["field"]
            if field not in episode:
                raise DataError(f"{origin}: action space '{space_name}' names field '{field}' which is missing")
            a = np.asarray(episode[field][:-1], dtype=np.float64)
            low, high = np.asarray(space["low"], float), np.asarray(space["high"], float)
            bad = (a < low - 1e-6) | (a > high + 1e-6)
            if bad.any():
                step, dim = (int(i) for i in np.argwhere(bad)[0])
                raise DataError(f"{origin}: action {a[step, dim]:.4g} at step {step} dim {dim} is outside "
                                f"[{low.flat[min(dim, low.size - 1)]:.4g}, {high.flat[min(dim, high.size - 1)]:.4g}]; "
                                f"fix the actions or widen the declared action range")

    def close(self) -> EpisodeStore:
        if not self.fields:
            self.abort()
            raise DataError(f"{self.out}: no episodes were written; check the source has data")
        fields = {k: app.close() for k, app in self.fields.items()}
        offsets = np.asarray(self.offsets, dtype=np.int64)
        np.save(self.tmp / INDEX, offsets)
        index_sha = hashlib.sha256(offsets.tobytes()).hexdigest()
        frames = fields["frames"]["shape"]
        manifest = {
            "format": FORMAT, **self.meta,
            "episodes": len(offsets) - 1, "frames": int(offsets[-1]),
            "resolution": [frames[2], frames[3]],
            "lengths": {"min": int(np.diff(offsets).min()), "max": int(np.diff(offsets).max())},
            "fields": fields,
            "episode_index": {"file": INDEX, "sha256": index_sha},
            "actions": self.actions, "default_action": self.default_action,
            "content_hash": content_hash(fields, index_sha, self.actions),
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
        (self.tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, default=_json_default) + "\n")
        fsync_tree(self.tmp)  # whole on disk before the rename makes it the store
        if self.out.exists() and self.overwrite:
            shutil.rmtree(self.out)
        try:
            replace(self.tmp, self.out)
        except OSError as err:
            self.abort()
            raise DataError(f"{self.out}: cannot move the finished store into place ({err}); remove it and retry")
        return open_store(self.out, verify=False)

    def abort(self) -> None:
        for app in self.fields.values():
            app.abort()
        shutil.rmtree(self.tmp, ignore_errors=True)


def _json_default(obj: Any):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(type(obj))


def write_store(out: Path, episodes: Iterable[tuple[str, dict]], **meta) -> EpisodeStore:
    """Write (origin, episode) pairs to `out` atomically; see StoreWriter."""
    with StoreWriter(out, **meta) as writer:
        for origin, episode in episodes:
            writer.add(episode, origin)
        return writer.close()


def clean_temp(out: Path) -> None:
    """Remove temp directories a killed writer left beside `out` (call only while holding out's lock)."""
    for stale in Path(out).parent.glob(f".{Path(out).name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)


# ----------------------------------------------------------------------------------------------------------- reading
def _sha256_file(path: Path, offset: int = 0) -> str:
    sha = hashlib.sha256()
    with open(path, "rb") as fh:
        fh.seek(offset)
        while chunk := fh.read(1 << 24):
            sha.update(chunk)
    return sha.hexdigest()


class EpisodeStore:
    """A read-only, memory-mapped view of a store directory."""

    def __init__(self, path: Path, manifest: dict):
        self.path = Path(path)
        self.manifest = manifest
        self.content_hash: str = manifest["content_hash"]
        self.offsets = np.load(self.path / INDEX)
        self._fields: dict[str, np.memmap] = {}

    # sizes
    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def num_frames(self) -> int:
        return int(self.offsets[-1])

    @property
    def num_episodes(self) -> int:
        return len(self.offsets) - 1

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    @property
    def resolution(self) -> tuple[int, int]:
        h, w = self.manifest["resolution"]
        return int(h), int(w)

    @property
    def field_names(self) -> list[str]:
        return list(self.manifest["fields"])

    # arrays
    def field(self, name: str) -> np.ndarray:
        """A per-frame array (N,...), memory-mapped read-only."""
        if name not in self._fields:
            if name not in self.manifest["fields"]:
                raise DataError(f"{self.path / MANIFEST}: no field '{name}' (fields: {', '.join(self.field_names)})")
            self._fields[name] = np.load(self.path / self.manifest["fields"][name]["file"], mmap_mode="r")
        return self._fields[name]

    @property
    def frames(self) -> np.ndarray:
        """uint8 (N,3,H,W), memory-mapped: index it with frame indices, e.g. frames[window.frame_index[idx]]."""
        return self.field("frames")

    def episode(self, e: int) -> dict[str, np.ndarray]:
        lo, hi = int(self.offsets[e]), int(self.offsets[e + 1])
        return {k: self.field(k)[lo:hi] for k in self.field_names}

    def action_space(self, name: str | None = None) -> tuple[str, np.ndarray, np.ndarray] | None:
        """(field, low, high) of the named (or default) action space, or None when the store has no actions."""
        spaces = self.manifest.get("actions") or {}
        if not spaces:
            if name:
                raise DataError(f"{self.path / MANIFEST}: data.action='{name}' but this dataset has no actions; "
                                f"set data.action=null")
            return None
        name = name or self.manifest.get("default_action") or next(iter(spaces))
        if name not in spaces:
            raise DataError(f"{self.path / MANIFEST}: unknown action space '{name}' "
                            f"(available: {', '.join(spaces)}); set data.action to one of them")
        s = spaces[name]
        return s["field"], np.asarray(s["low"], np.float32), np.asarray(s["high"], np.float32)

    def verify(self) -> None:
        """Recompute every file's sha256 and the content hash; a mismatch raises DataError naming the file."""
        man = self.manifest
        fix = f"regenerate it (zoo data make ...) or delete {self.path}"
        index_sha = hashlib.sha256(np.ascontiguousarray(self.offsets).tobytes()).hexdigest()
        if index_sha != man["episode_index"]["sha256"]:
            raise DataError(f"{self.path / INDEX}: episode index does not match the manifest hash; {fix}")
        for key, spec in man["fields"].items():
            path = self.path / spec["file"]
            arr = self.field(key)
            if list(arr.shape) != list(spec["shape"]):
                raise DataError(f"{path}: shape {list(arr.shape)} does not match the manifest's {spec['shape']}; {fix}")
            if _sha256_file(path, arr.offset) != spec["sha256"]:
                raise DataError(f"{path}: content hash does not match {self.path / MANIFEST}; the file was modified "
                                f"or half-copied; {fix}")
        if content_hash(man["fields"], index_sha, man.get("actions") or {}) != self.content_hash:
            raise DataError(f"{self.path / MANIFEST}: content_hash does not match the fields it lists; the manifest "
                            f"was edited; {fix}")

    def info(self) -> str:
        m = self.manifest
        h, w = self.resolution
        size = sum((self.path / s["file"]).stat().st_size for s in m["fields"].values())
        lines = [f"{self.path}",
                 f"  name        {m['name']}  (source: {m['source']})",
                 f"  episodes    {self.num_episodes}  frames {self.num_frames}  length {m['lengths']['min']}"
                 + (f"..{m['lengths']['max']}" if m['lengths']['max'] != m['lengths']['min'] else ""),
                 f"  resolution  {h}x{w}   on disk {size / 2**20:.1f} MiB",
                 f"  hash        {self.content_hash}"]
        for key, spec in m["fields"].items():
            lines.append(f"  field       {key:14s} {np.dtype(spec['dtype']).name:8s} {tuple(spec['shape'])}")
        for key, s in (m.get("actions") or {}).items():
            star = " (default)" if key == m.get("default_action") else ""
            lines.append(f"  actions     {key}{star}: field {s['field']}, range {s['low']} .. {s['high']}")
        if m.get("params"):
            lines.append(f"  params      {json.dumps(m['params'], sort_keys=True)}")
        return "\n".join(lines)


def is_store(path: Path) -> bool:
    return (Path(path) / MANIFEST).is_file()


def open_store(path: Path, verify: bool = True) -> EpisodeStore:
    """Open a store directory; with verify, every file is hashed against the manifest first."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such dataset directory; make one with `zoo data make shapes --out {path}`")
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise DataError(f"{mpath}: missing; {path} is not a zoo episode store (make one with `zoo data make`)")
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DataError(f"{mpath}: unreadable manifest ({err}); regenerate the dataset")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise DataError(f"{mpath}: format {found!r} is not {FORMAT!r}; regenerate the dataset")
    missing = [k for k in ("fields", "episode_index") if not isinstance(manifest.get(k), dict)]
    if missing:
        raise DataError(f"{mpath}: the manifest lacks {' and '.join(missing)}; regenerate the dataset")
    specs = [*manifest["fields"].values(), manifest["episode_index"]]
    if not all(isinstance(spec, dict) and isinstance(spec.get("file"), str) for spec in specs):
        raise DataError(f"{mpath}: a field in the manifest names no file; regenerate the dataset")
    for spec in specs:
        if not (path / spec["file"]).is_file():
            raise DataError(f"{path / spec['file']}: missing file listed in the manifest; regenerate the dataset")
    try:
        store = EpisodeStore(path, manifest)
        if verify:
            store.verify()
    except DataError:
        raise
    except (ValueError, OSError, KeyError) as err:  # a truncated or malformed .npy
        raise DataError(f"{path}: cannot read the store ({type(err).__name__}: {err}); regenerate the dataset")
    log.debug("opened store %s (%d episodes, %d frames)", path, store.num_episodes, store.num_frames)
    return store

