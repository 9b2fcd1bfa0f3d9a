"""Readers: videos (PyAV), frame images, npz / HDF5 episodes, a LeRobot-format folder; read back as windows."""
import json
from fractions import Fraction

import numpy as np
import pytest

from zoo.data import load_splits

av = pytest.importorskip("av")


def moving_square(length, h=40, w=48, seed=0):
    """Frames with a bright square sliding right; easy to check after lossy coding."""
    rng = np.random.default_rng(seed)
    frames = np.full((length, h, w, 3), 30, np.uint8)
    y = int(rng.integers(4, h - 14))
    for t in range(length):
        x = 6 + 2 * t
        frames[t, y:y + 10, x:x + 10] = (230, 200, 40)
    return frames


def write_video(path, frames, fps=10, codec="libx264"):
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height = frames.shape[2], frames.shape[1]
        stream.pix_fmt = "yuv420p"
        stream.time_base = Fraction(1, fps)
        for i, f in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(f, format="rgb24")
            frame.pts = i
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def windows_cfg(**kw):
    return {"windows": {"train": 6, "val": 2, "test": 2, "stride": 1}, "split": [1, 1, 1], "image_size": 32, **kw}


def test_video_folder(tmp_path):
    src = tmp_path / "videos"
    (src / "sub").mkdir(parents=True)
    write_video(src / "a.mp4", moving_square(12, seed=0))
    write_video(src / "b.mp4", moving_square(10, seed=1))
    write_video(src / "sub" / "c.webm", moving_square(9, seed=2), codec="libvpx")
    splits = load_splits(windows_cfg(source="videos", name="vids", path=str(src)), frames=4, seed=0, root=tmp_path)
    store = splits.store
    assert store.num_episodes == 3 and sorted(store.lengths.tolist()) == [9, 10, 12]
    assert store.resolution == (32, 32)
    assert splits.train.actions is None and splits.train.action_labels is None
    clip = splits.train.frames([0])
    assert clip.shape == (1, 4, 3, 32, 32) and clip.dtype == np.uint8
    # the square moves right: its brightness centroid increases along x
    x = np.arange(32)
    cols = np.clip(clip[0, :, 0].astype(float) - 100, 0, None).sum(axis=1)  # (T, W) bright red per column
    centroid = (cols * x).sum(1) / cols.sum(1)
    assert np.all(np.diff(centroid) > 0)
    # cached: a second load reads the store without decoding
    again = load_splits(windows_cfg(source="videos", name="vids", path=str(src)), frames=4, seed=0, root=tmp_path)
    assert again.store.path == store.path


def test_video_every_and_cut(tmp_path):
    src = tmp_path / "v"
    src.mkdir()
    write_video(src / "long.mp4", moving_square(20))
    two = {"split": [1, 1, 0], "windows": {"train": 2, "val": 2, "test": 0}}
    splits = load_splits(windows_cfg(source="videos", path=str(src), every=2, cut=5, **two), frames=3, seed=0,
                         root=tmp_path)
    assert splits.store.lengths.tolist() == [5, 5] and len(splits.test) == 0
    splits = load_splits(windows_cfg(source="videos", path=str(src), cut=6, **two), frames=3, seed=0, root=tmp_path)
    assert splits.store.lengths.tolist() == [6, 6, 6, 2]


def test_image_folder_of_episode_folders(tmp_path):
    from PIL import Image

    src = tmp_path / "frames"
    for e in range(3):
        (src / f"ep{e}").mkdir(parents=True)
        for t, f in enumerate(moving_square(8 + e, seed=e)):
            Image.fromarray(f).save(src / f"ep{e}" / f"frame_{t}.png")  # frame_10 sorts after frame_9
    splits = load_splits(windows_cfg(source="images", path=str(src)), frames=4, seed=0, root=tmp_path)
    assert splits.store.lengths.tolist() == [8, 9, 10]
    ep = splits.store.episode(2)["frames"]
    from zoo.data.readers import fit

    np.testing.assert_array_equal(ep[9], fit(Image.fromarray(moving_square(10, seed=2)[9]), 32))


def test_single_image_folder_is_one_episode(tmp_path):
    from PIL import Image

    src = tmp_path / "frames"
    src.mkdir()
    for t, f in enumerate(moving_square(12)):
        Image.fromarray(f).save(src / f"{t:03d}.jpg")
    cfg = windows_cfg(source="images", path=str(src), cut=4)
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    assert splits.store.num_episodes == 3 and len(splits.train) + len(splits.val) + len(splits.test) == 3


def test_npz_episodes_with_actions(tmp_path):
    src = tmp_path / "eps"
    src.mkdir()
    rng = np.random.default_rng(0)
    raw = []
    for e in range(4):
        L = 10
        actions = rng.uniform(-2, 2, size=(L - 1, 3)).astype(np.float32)
        raw.append(actions)
        np.savez(src / f"ep_{e}.npz", frames=moving_square(L, 32, 32, seed=e), actions=actions,
                 qpos=rng.normal(size=(L, 5)).astype(np.float32))
    cfg = windows_cfg(source="episodes", path=str(src), action_range=[-2, 2])
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    w = splits.train
    assert w.actions.shape == (len(w), 3, 3) and np.abs(w.actions).max() <= 1
    assert "qpos" in w.states and w.states["qpos"].shape == (len(w), 4, 5)
    # the scaled actions are the raw ones / 2, taken at the window's transitions
    e, start = w.episode[0], w.frame_index[0, 0] - splits.store.offsets[w.episode[0]]
    np.testing.assert_allclose(w.actions[0], raw[e][start:start + 3] / 2, atol=1e-6)
    # no declared range: the data's own min..max maps to [-1, 1]
    inferred = load_splits(windows_cfg(source="episodes", path=str(src)), frames=4, seed=0, root=tmp_path)
    all_a = np.concatenate([inferred.train.actions, inferred.val.actions, inferred.test.actions])
    assert all_a.min() >= -1 and all_a.max() <= 1


def test_hdf5_episodes(tmp_path):
    h5py = pytest.importorskip("h5py")
    src = tmp_path / "h5"
    src.mkdir()
    for e in range(3):
        with h5py.File(src / f"{e}.h5", "w") as h:
            h["obs/pixels"] = moving_square(8, 32, 32, seed=e).transpose(0, 3, 1, 2)  # (L,3,H,W) works too
            h["act"] = np.zeros((8, 2), np.float32)
    cfg = windows_cfg(source="episodes", path=str(src), keys={"frames": "obs/pixels", "actions": "act"})
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    assert splits.store.num_episodes == 3 and splits.train.actions.shape[-1] == 2


def _lerobot_info(version, fps, H, W, data_path, video_path):
    return {"codebase_version": version, "fps": fps, "chunks_size": 1000, "data_path": data_path,
            "video_path": video_path,
            "features": {"observation.image": {"dtype": "video", "shape": [H, W, 3]},
                         "observation.state": {"dtype": "float32", "shape": [2]},
                         "action": {"dtype": "float32", "shape": [2]},
                         "episode_index": {"dtype": "int64", "shape": [1]},
                         "frame_index": {"dtype": "int64", "shape": [1]}}}


def _table(ep, L, offset=0):
    import pyarrow as pa

    a = (np.arange(L * 2, dtype=np.float32).reshape(L, 2) + 100 * ep) / 100
    return pa.table({"episode_index": np.full(L, ep, np.int64), "frame_index": np.arange(L, dtype=np.int64),
                     "index": np.arange(L, dtype=np.int64) + offset, "timestamp": np.arange(L, dtype=np.float32) / 10,
                     "action": [list(r) for r in a], "observation.state": [list(r) for r in a]})


def test_lerobot_v2(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    root = tmp_path / "lr2"
    (root / "meta").mkdir(parents=True)
    info = _lerobot_info("v2.1", 10, 40, 48, "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
                         "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4")
    (root / "meta" / "info.json").write_text(json.dumps(info))
    for ep, L in enumerate([9, 7, 8]):
        (root / "data" / "chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(_table(ep, L), root / "data" / "chunk-000" / f"episode_{ep:06d}.parquet")
        vdir = root / "videos" / "chunk-000" / "observation.image"
        vdir.mkdir(parents=True, exist_ok=True)
        write_video(vdir / f"episode_{ep:06d}.mp4", moving_square(L, seed=ep))
    splits = load_splits(windows_cfg(source="lerobot", path=str(root), action_range=[0, 4]), frames=4, seed=0,
                         root=tmp_path)
    assert splits.store.lengths.tolist() == [9, 7, 8]
    assert "state" in splits.train.states and splits.train.actions.shape[-1] == 2


def test_lerobot_v3_multi_episode_files(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    root = tmp_path / "lr3"
    for d in ("meta/episodes/chunk-000", "data/chunk-000", "videos/observation.image/chunk-000"):
        (root / d).mkdir(parents=True)
    info = _lerobot_info("v3.0", 10, 40, 48, "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                         "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4")
    (root / "meta" / "info.json").write_text(json.dumps(info))
    lengths = [6, 9]
    pq.write_table(pa.concat_tables([_table(0, 6), _table(1, 9, 6)]), root / "data/chunk-000/file-000.parquet")
    frames = np.concatenate([moving_square(6, seed=0), moving_square(9, seed=1)])
    write_video(root / "videos/observation.image/chunk-000/file-000.mp4", frames)
    k = "videos/observation.image"
    meta = pa.table({"episode_index": [0, 1], f"{k}/chunk_index": [0, 0], f"{k}/file_index": [0, 0],
                     f"{k}/from_timestamp": [0.0, 0.6], f"{k}/to_timestamp": [0.6, 1.5]})
    pq.write_table(meta, root / "meta/episodes/chunk-000/file-000.parquet")
    splits = load_splits(windows_cfg(source="lerobot", path=str(root), split=[1, 1, 0],
                                     windows={"train": 3, "val": 3, "test": 0}), frames=3, seed=0, root=tmp_path)
    assert splits.store.lengths.tolist() == lengths
    # episode 1's first frame is the first frame of its own clip, not episode 0's tail
    from PIL import Image

    from zoo.data.readers import fit

    first = fit(Image.fromarray(moving_square(9, seed=1)[0]), 32).astype(int)
    got = splits.store.episode(1)["frames"][0].astype(int)
    assert np.abs(got - first).mean() < 8


def test_lerobot_images_inline(tmp_path):
    import io

    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq
    from PIL import Image

    root = tmp_path / "lri"
    (root / "meta").mkdir(parents=True)
    info = _lerobot_info("v2.1", 10, 40, 48, "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
                         None)
    info["features"]["observation.image"]["dtype"] = "image"
    (root / "meta" / "info.json").write_text(json.dumps(info))
    (root / "data" / "chunk-000").mkdir(parents=True)
    for ep in range(3):
        t = _table(ep, 6)
        cells = []
        for f in moving_square(6, seed=ep):
            buf = io.BytesIO()
            Image.fromarray(f).save(buf, format="PNG")
            cells.append({"bytes": buf.getvalue(), "path": None})
        t = t.append_column("observation.image", pa.array(cells))
        pq.write_table(t, root / "data" / "chunk-000" / f"episode_{ep:06d}.parquet")
    splits = load_splits(windows_cfg(source="lerobot", path=str(root)), frames=4, seed=0, root=tmp_path)
    assert splits.store.lengths.tolist() == [6, 6, 6]
    from zoo.data.readers import fit

    np.testing.assert_array_equal(splits.store.episode(1)["frames"][2],
                                  fit(Image.fromarray(moving_square(6, seed=1)[2]), 32))
