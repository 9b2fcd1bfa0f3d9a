"""Readers for the user's own data; each yields episodes that `zoo.data.sources` writes into an episode store.

- `videos`:   a folder of videos (mp4, webm, mkv, mov, avi; searched recursively), one episode per file (PyAV)
- `images`:   a folder of frame images (one episode), or a folder of such folders (one episode each) (PIL)
- `episodes`: a folder of .npz / .h5 / .hdf5 files, one episode each: frames (L,H,W,3) or (L,3,H,W) uint8, optional
              actions (L-1,A) or (L,A), any other per-frame arrays kept as states
- `lerobot`:  a local LeRobot-format dataset (meta/info.json + parquet + mp4, v2.x and v3.x), read with pyarrow and
              PyAV; no lerobot dependency

Frames are brought to image_size x image_size: `crop: center` crops the central square then resizes, `crop: resize`
stretches. `image_size: null` keeps the native size (then every episode must have the same size).
"""
from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from registry import require
from zoo.data.errors import DataError, log

VIDEO_EXT = (".mp4", ".webm", ".mkv", ".mov", ".avi", ".m4v")
IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".webp", ".tif", ".tiff")
EPISODE_EXT = (".npz", ".h5", ".hdf5")


def natural_key(path: Path):
    """frame_2 before frame_10."""
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", str(path))]


def fit(img, size: int | None, crop: str = "center") -> np.ndarray:
    """A PIL image -> uint8 (3,S,S)."""
    from PIL import Image

    if img.mode != "RGB":
        img = img.convert("RGB")
    if size is not None and img.size != (size, size):
        w, h = img.size
        if crop == "center" and w != h:
            side = min(w, h)
            left, top = (w - side) // 2, (h - side) // 2
            img = img.crop((left, top, left + side, top + side))
        elif crop not in ("center", "resize"):
            raise DataError(f"data.crop={crop!r}: use center or resize")
        img = img.resize((size, size), Image.Resampling.BICUBIC, reducing_gap=2.0)
    return np.asarray(img, dtype=np.uint8).transpose(2, 0, 1)


def fit_array(frames: np.ndarray, size: int | None, crop: str, origin: str) -> np.ndarray:
    """A frame array (L,H,W,3), (L,3,H,W) or (L,H,W), uint8 or float in [0,1] -> uint8 (L,3,S,S)."""
    from PIL import Image

    a = np.asarray(frames)
    if a.ndim == 3:
        a = np.repeat(a[..., None], 3, axis=-1)
    if a.ndim != 4 or 3 not in (a.shape[1], a.shape[-1]):
        raise DataError(f"{origin}: frames have shape {a.shape}; expected (L,H,W,3) or (L,3,H,W) RGB")
    if a.dtype != np.uint8:
        if a.dtype.kind != "f" or not np.all(np.isfinite(a)):
            raise DataError(f"{origin}: frames are {a.dtype}; store them as uint8 0..255 (or float 0..1)")
        if a.min() < 0 or a.max() > 1.0:
            raise DataError(f"{origin}: float frames span {a.min():.3g}..{a.max():.3g}; scale them to 0..1 or "
                            f"store uint8")
        a = np.round(a * 255).astype(np.uint8)
    chw = a.shape[1] == 3 and a.shape[-1] != 3
    hw = a.shape[2:4] if chw else a.shape[1:3]
    if size is None or hw == (size, size):
        return np.ascontiguousarray(a if chw else a.transpose(0, 3, 1, 2))
    hwc = a.transpose(0, 2, 3, 1) if chw else a
    return np.stack([fit(Image.fromarray(f), size, crop) for f in hwc])


def _listing(files: list[Path], root: Path) -> list:
    out = []
    for f in files:
        st = f.stat()
        out.append([str(f.relative_to(root)), st.st_size, st.st_mtime_ns])
    return out


def _folder(path: str | None, source: str) -> Path:
    if not path:
        raise DataError(f"data.path is null but data.source={source} reads a folder; set data.path=/your/folder")
    p = Path(path).expanduser()
    if not p.exists():
        raise DataError(f"{p}: no such folder; set data.path to an existing folder of {source}")
    return p


class Reader:
    """One input source: a fingerprint of its files (for the cache key), its episodes, its action spaces."""

    source = ""

    def __init__(self, path: str | None, image_size: int | None, crop: str = "center", **options: Any):
        self.root = _folder(path, self.source)
        self.image_size, self.crop, self.options = image_size, crop, options
        self.fps: float | None = None
        self.files = self._find()

    def _find(self) -> list[Path]:
        raise NotImplementedError

    def fingerprint(self) -> dict:
        return {"source": self.source, "root": str(self.root.resolve()), "files": _listing(self.files, self.root)}

    def episodes(self) -> Iterator[tuple[str, dict]]:
        raise NotImplementedError

    def action_spaces(self) -> dict:
        """Known after `episodes()` was consumed."""
        return {}


# ------------------------------------------------------------------------------------------------------------ videos
def decode_video(path: Path, size: int | None, crop: str, every: int = 1,
                 window: tuple[float, float] | None = None) -> tuple[np.ndarray, float | None]:
    """All frames (or those with time in [from, to)) as uint8 (L,3,S,S), and the stream's fps."""
    av = require("av", "data", f"{path}: decoding video")

    frames = []
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise DataError(f"{path}: has no video stream; remove it from the folder")
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            fps = float(stream.average_rate) if stream.average_rate else None
            i = 0
            for frame in container.decode(stream):
                if window is not None:
                    t = frame.time if frame.time is not None else i / (fps or 1.0)
                    half = 0.5 / (fps or 1000.0)
                    if t < window[0] - half:
                        i += 1
                        continue
                    if t >= window[1] - half:
                        break
                if i % every == 0 or window is not None:
                    frames.append(fit(frame.to_image(), size, crop))
                i += 1
    except DataError:
        raise
    except (av.FFmpegError, OSError, ValueError, EOFError) as err:
        raise DataError(f"{path}: corrupt or unreadable video ({type(err).__name__}: {err}); re-encode it "
                        f"(ffmpeg -i in out.mp4) or remove it from the folder") from None
    if not frames:
        raise DataError(f"{path}: no decodable frames; re-encode the video or remove it from the folder")
    return np.stack(frames), fps


class VideoFolder(Reader):
    source = "videos"

    def _find(self) -> list[Path]:
        if self.root.is_file():
            files = [self.root] if self.root.suffix.lower() in VIDEO_EXT else []
            self.root = self.root.parent
        else:
            files = sorted((p for p in self.root.rglob("*") if p.suffix.lower() in VIDEO_EXT and p.is_file()),
                           key=natural_key)
        if not files:
            raise DataError(f"{self.root}: no videos ({', '.join('*' + e for e in VIDEO_EXT)}) found; "
                            f"put videos there or point data.path at another folder")
        return files

    def episodes(self):
        every = int(self.options.get("every") or 1)
        for f in self.files:
            frames, self.fps = decode_video(f, self.image_size, self.crop, every)
            yield str(f), {"frames": frames}


# ------------------------------------------------------------------------------------------------------------ images
def load_image(path: Path):
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            img.load()
            return img.convert("RGB")
    except (UnidentifiedImageError, OSError, ValueError) as err:
        raise DataError(f"{path}: corrupt or unreadable image ({type(err).__name__}); replace or remove it") from None


class ImageFolder(Reader):
    source = "images"

    def _find(self) -> list[Path]:
        if not self.root.is_dir():
            raise DataError(f"{self.root}: not a folder; set data.path to a folder of frame images")
        direct = sorted((p for p in self.root.iterdir() if p.suffix.lower() in IMAGE_EXT), key=natural_key)
        if direct:
            self.groups = [direct]
        else:
            self.groups = []
            for sub in sorted((p for p in self.root.iterdir() if p.is_dir()), key=natural_key):
                imgs = sorted((p for p in sub.iterdir() if p.suffix.lower() in IMAGE_EXT), key=natural_key)
                if imgs:
                    self.groups.append(imgs)
        files = [f for g in self.groups for f in g]
        if not files:
            raise DataError(f"{self.root}: no images ({', '.join('*' + e for e in IMAGE_EXT)}) in it or its "
                            f"subfolders; put frames there (one subfolder per episode) or fix data.path")
        return files

    def episodes(self):
        for group in self.groups:
            first = load_image(group[0])
            frames = []
            for f in group:
                img = first if f is group[0] else load_image(f)
                if img.size != first.size:
                    raise DataError(f"{f}: frame size {img.size[0]}x{img.size[1]} differs from {group[0].name} "
                                    f"({first.size[0]}x{first.size[1]}) in the same episode: frames of mixed sizes; "
                                    f"resize them to one size or move them to separate episode folders")
                frames.append(fit(img, self.image_size, self.crop))
            yield str(group[0].parent), {"frames": np.stack(frames)}


# ---------------------------------------------------------------------------------------------- episode files (npz)
def _check_actions(actions: np.ndarray, origin: str, length: int, action_range) -> np.ndarray:
    """(L-1,A) or (L,A) -> float32 (L,A) with the padding row zeroed; NaN / out-of-range raise."""
    a = np.asarray(actions)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or len(a) not in (length - 1, length):
        raise DataError(f"{origin}: actions have shape {tuple(np.shape(actions))} but the episode has {length} "
                        f"frames; store (L-1,A) actions (one per transition) or (L,A)")
    a = a.astype(np.float32)[: length - 1]
    bad = ~np.isfinite(a)
    if bad.any():
        step, dim = (int(i) for i in np.argwhere(bad)[0])
        raise DataError(f"{origin}: actions contain NaN/inf (first at step {step}, dim {dim}); fix or drop "
                        f"those steps")
    if action_range is not None:
        low, high = np.broadcast_to(np.asarray(action_range[0], np.float32), a.shape[1:]), \
            np.broadcast_to(np.asarray(action_range[1], np.float32), a.shape[1:])
        out = (a < low) | (a > high)
        if out.any():
            step, dim = (int(i) for i in np.argwhere(out)[0])
            raise DataError(f"{origin}: action {a[step, dim]:.4g} at step {step} dim {dim} is out of range "
                            f"[{low[dim]:.4g}, {high[dim]:.4g}] (data.action_range); fix the file or widen "
                            f"data.action_range")
    return np.concatenate([a, np.zeros((1, a.shape[1]), np.float32)])


class _ActionRange:
    """Running min/max for action spaces inferred from the data."""

    def __init__(self, action_range):
        self.declared = action_range
        self.low = self.high = None

    def update(self, a: np.ndarray) -> None:
        if len(a) < 2:
            return
        lo, hi = a[:-1].min(axis=0), a[:-1].max(axis=0)
        self.low = lo if self.low is None else np.minimum(self.low, lo)
        self.high = hi if self.high is None else np.maximum(self.high, hi)

    def spaces(self, field: str = "actions") -> dict:
        if self.low is None:
            return {}
        if self.declared is not None:
            low = np.broadcast_to(np.asarray(self.declared[0], float), self.low.shape)
            high = np.broadcast_to(np.asarray(self.declared[1], float), self.low.shape)
        else:  # inferred: the data's own min..max (a constant dim gets a unit range)
            low, high = self.low.astype(float), self.high.astype(float)
            flat = high - low < 1e-8
            low, high = np.where(flat, low - 1, low), np.where(flat, high + 1, high)
        return {"actions": {"field": field, "low": low.tolist(), "high": high.tolist(),
                            "inferred": self.declared is None}}


def _field_name(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", key.strip("/")).strip("_") or "field"


class EpisodeFiles(Reader):
    source = "episodes"

    def _find(self) -> list[Path]:
        if self.root.is_file():
            files, self.root = [self.root], self.root.parent
        else:
            files = sorted((p for p in self.root.rglob("*") if p.suffix.lower() in EPISODE_EXT), key=natural_key)
        if not files:
            raise DataError(f"{self.root}: no episode files (*.npz, *.h5, *.hdf5) found; save one file per episode "
                            f"there or fix data.path")
        return files

    def _arrays(self, f: Path) -> dict[str, np.ndarray]:
        if f.suffix.lower() == ".npz":
            try:
                with np.load(f, allow_pickle=False) as z:
                    return {k: z[k] for k in z.files}
            except (OSError, ValueError, EOFError) as err:
                raise DataError(f"{f}: corrupt or unreadable npz ({type(err).__name__}: {err}); re-save it") from None
        h5py = require("h5py", "data", f"{f}: reading HDF5 (or save episodes as .npz)")
        out: dict[str, np.ndarray] = {}
        try:
            with h5py.File(f, "r") as h:
                h.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset)
                             and obj.shape else None)
        except OSError as err:
            raise DataError(f"{f}: corrupt or unreadable HDF5 ({err}); re-save it") from None
        return out

    def episodes(self):
        keys = {"frames": "frames", "actions": "actions", **(self.options.get("keys") or {})}
        self.range = _ActionRange(self.options.get("action_range"))
        has_actions = None
        for f in self.files:
            arrays = self._arrays(f)
            if keys["frames"] not in arrays:
                raise DataError(f"{f}: no '{keys['frames']}' array (has: {', '.join(arrays) or 'none'}); "
                                f"set data.keys.frames to the frames' name")
            frames = fit_array(arrays.pop(keys["frames"]), self.image_size, self.crop, str(f))
            L = len(frames)
            episode = {"frames": frames}
            actions = arrays.pop(keys["actions"], None) if keys.get("actions") else None
            if has_actions is None:
                has_actions = actions is not None
            elif has_actions != (actions is not None):
                raise DataError(f"{f}: {'has' if actions is not None else 'lacks'} '{keys['actions']}' unlike the "
                                f"first episode file; give every episode actions or none")
            if actions is not None:
                episode["actions"] = _check_actions(actions, str(f), L, self.range.declared)
                self.range.update(episode["actions"])
            labels = arrays.pop("action_labels", None)
            if labels is not None and len(labels) in (L - 1, L):
                lab = np.full(L, -1, np.int64)
                lab[: L - 1] = np.asarray(labels).reshape(len(labels))[: L - 1]
                episode["action_labels"] = lab
            for k, v in arrays.items():  # other per-frame arrays are states
                if v.ndim >= 1 and len(v) == L and v.dtype.kind in "fiub":
                    v = v.reshape(L, -1) if v.ndim > 2 else v
                    episode[_field_name(k)] = v.astype(np.float32) if v.dtype.kind == "f" else v
            yield str(f), episode

    def action_spaces(self) -> dict:
        return self.range.spaces() if hasattr(self, "range") else {}


# ----------------------------------------------------------------------------------------------------------- lerobot
class LeRobotDataset(Reader):
    """A local LeRobot dataset folder (v2.x: one parquet / mp4 per episode; v3.x: multi-episode files)."""

    source = "lerobot"

    def _find(self) -> list[Path]:
        info_path = self.root / "meta" / "info.json"
        if not info_path.is_file():
            raise DataError(f"{info_path}: missing; {self.root} is not a LeRobot dataset (expected meta/info.json, "
                            f"data/ and videos/)")
        try:
            self.info = json.loads(info_path.read_text())
        except json.JSONDecodeError as err:
            raise DataError(f"{info_path}: invalid JSON ({err}); restore the file") from None
        feats = self.info.get("features", {})
        cams = [k for k, v in feats.items() if v.get("dtype") in ("video", "image")]
        self.camera = self.options.get("camera") or (cams[0] if cams else None)
        if self.camera not in cams:
            raise DataError(f"{info_path}: camera '{self.camera}' is not a video/image feature (cameras: "
                            f"{', '.join(cams) or 'none'}); set data.camera")
        self.is_video = feats[self.camera]["dtype"] == "video"
        self.version = str(self.info.get("codebase_version", "v2.1"))
        self.fps = self.info.get("fps")
        data = sorted((self.root / "data").rglob("*.parquet"), key=natural_key)
        if not data:
            raise DataError(f"{self.root / 'data'}: no parquet files; the LeRobot dataset is incomplete")
        files = list(data)
        if self.is_video:
            files += sorted((self.root / "videos").rglob("*.mp4"), key=natural_key)
        return files

    def _video_for(self, ep: int, meta: dict | None) -> tuple[Path, tuple[float, float] | None]:
        tmpl = self.info.get("video_path")
        if not tmpl:
            raise DataError(f"{self.root / 'meta' / 'info.json'}: no video_path template; the dataset is incomplete")
        if self.version.startswith("v2") or meta is None:
            chunk = ep // int(self.info.get("chunks_size", 1000))
            return self.root / tmpl.format(episode_chunk=chunk, video_key=self.camera, episode_index=ep), None
        k = f"videos/{self.camera}"
        path = self.root / tmpl.format(video_key=self.camera, chunk_index=int(meta[f"{k}/chunk_index"]),
                                       file_index=int(meta[f"{k}/file_index"]))
        return path, (float(meta[f"{k}/from_timestamp"]), float(meta[f"{k}/to_timestamp"]))

    def episodes(self):
        import io

        import pyarrow as pa
        import pyarrow.parquet as pq
        from PIL import Image

        feats = self.info.get("features", {})
        action_key = self.options.get("action_key") or "action"
        state_key = "observation.state"
        self.range = _ActionRange(self.options.get("action_range"))
        ep_meta: dict[int, dict] = {}
        if not self.version.startswith("v2"):
            for f in sorted((self.root / "meta" / "episodes").rglob("*.parquet"), key=natural_key):
                for row in pq.read_table(f).to_pylist():
                    ep_meta[int(row["episode_index"])] = row
        columns = ["episode_index", "frame_index"] + [k for k in (action_key, state_key) if k in feats]
        if not self.is_video:
            columns.append(self.camera)
        rows: dict[int, list] = {}
        for f in self.files:
            if f.suffix != ".parquet":
                continue
            try:
                table = pq.read_table(f, columns=columns)
            except (OSError, ValueError, pa.ArrowException) as err:
                raise DataError(f"{f}: unreadable parquet ({type(err).__name__}: {err}); restore the file") from None
            for ep, group in _group_by_episode(table).items():
                rows.setdefault(ep, []).append((f, group))
        for ep in sorted(rows):
            parts = rows[ep]
            origin = str(parts[0][0])
            table = {c: np.concatenate([g[c] for _, g in parts]) for c in parts[0][1]}
            order = np.argsort(table["frame_index"], kind="stable")
            table = {c: v[order] for c, v in table.items()}
            n = len(order)
            if self.is_video:
                path, window = self._video_for(ep, ep_meta.get(ep))
                if not path.is_file():
                    raise DataError(f"{path}: video of episode {ep} is missing; the LeRobot dataset is incomplete")
                frames, _ = decode_video(path, self.image_size, self.crop, 1, window)
                origin = str(path)
            else:
                frames = np.stack([fit(Image.open(io.BytesIO(cell["bytes"])), self.image_size, self.crop)
                                   for cell in table[self.camera]])
            if abs(len(frames) - n) > 1:
                log.warning("%s: %d video frames for %d parquet rows in episode %d; using the first %d",
                            origin, len(frames), n, ep, min(len(frames), n))
            L = min(len(frames), n)
            episode = {"frames": frames[:L]}
            if action_key in table:
                episode["actions"] = _check_actions(np.stack(table[action_key][:L]), f"{origin} (episode {ep})", L,
                                                    self.range.declared)
                self.range.update(episode["actions"])
            if state_key in table:
                episode["state"] = np.stack(table[state_key][:L]).astype(np.float32)
            yield origin, episode

    def action_spaces(self) -> dict:
        return self.range.spaces() if hasattr(self, "range") else {}


def _group_by_episode(table) -> dict[int, dict[str, np.ndarray]]:
    import pyarrow as pa

    cols = {}
    for name in table.column_names:
        col = table.column(name)
        try:
            cols[name] = col.to_numpy()
        except (pa.ArrowException, NotImplementedError, TypeError, ValueError):  # lists / structs
            cols[name] = np.array(col.to_pylist(), dtype=object)
        if cols[name].dtype == object and len(cols[name]) and isinstance(cols[name][0], (list, np.ndarray)):
            cols[name] = np.array([np.asarray(v, np.float64) for v in cols[name]])
    eps = cols["episode_index"].astype(np.int64)
    return {int(e): {k: v[eps == e] for k, v in cols.items()} for e in np.unique(eps)}


READERS: dict[str, type[Reader]] = {r.source: r for r in (VideoFolder, ImageFolder, EpisodeFiles, LeRobotDataset)}
