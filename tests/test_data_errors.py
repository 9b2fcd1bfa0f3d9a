"""Bad input: a one-line DataError naming the file, the problem and the fix; nothing half-written left behind."""
import json
from pathlib import Path

import numpy as np
import pytest

from zoo.data import DataError, load_splits, open_store
from zoo.data.cli import main as data_main
from zoo.data.store import write_store

WINDOWS = {"train": 2, "val": 1, "test": 1}


def load(tmp_path, **cfg):
    return load_splits({"image_size": 32, "windows": WINDOWS, **cfg}, frames=3, seed=0, root=tmp_path)


def assert_one_line(err: pytest.ExceptionInfo, *needles: str):
    msg = str(err.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, msg


def assert_nothing_left(tmp_path: Path):
    cache = tmp_path / ".cache" / "data"
    left = [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] if cache.exists() else []
    assert left == [], left


def video(path, n=6, size=(32, 32)):
    import av

    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=10)
        s.width, s.height, s.pix_fmt = size[1], size[0], "yuv420p"
        for i in range(n):
            frame = av.VideoFrame.from_ndarray(np.full((*size, 3), (20 * i) % 250, np.uint8), format="rgb24")
            for p in s.encode(frame):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def test_missing_folder(tmp_path):
    with pytest.raises(DataError) as err:
        load(tmp_path, source="videos", path=str(tmp_path / "nope"))
    assert_one_line(err, str(tmp_path / "nope"), "no such folder", "data.path")


def test_path_not_set(tmp_path):
    with pytest.raises(DataError) as err:
        load(tmp_path, source="images")
    assert_one_line(err, "data.path")


@pytest.mark.parametrize("source,what", [("videos", "no videos"), ("images", "no images"),
                                         ("episodes", "no episode files")])
def test_empty_folder(tmp_path, source, what):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError) as err:
        load(tmp_path, source=source, path=str(tmp_path / "empty"))
    assert_one_line(err, str(tmp_path / "empty"), what)
    assert_nothing_left(tmp_path)


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_corrupt_video(tmp_path, damage):
    pytest.importorskip("av")
    src = tmp_path / "v"
    src.mkdir()
    video(src / "a_good.mp4")
    bad = src / "b_bad.mp4"
    if damage == "garbage":
        bad.write_bytes(b"this is not a video" * 100)
    else:
        video(bad, n=30)
        data = bad.read_bytes()
        bad.write_bytes(data[: len(data) // 3])
    with pytest.raises(DataError) as err:
        load(tmp_path, source="videos", path=str(src))
    assert_one_line(err, str(bad))
    assert "corrupt" in str(err.value) or "no decodable" in str(err.value)
    assert_nothing_left(tmp_path)  # the good video's episode was not kept in a half store


def test_frames_of_mixed_sizes_in_an_image_folder(tmp_path):
    from PIL import Image

    src = tmp_path / "frames"
    src.mkdir()
    for t in range(4):
        Image.new("RGB", (32, 32), (t * 40, 0, 0)).save(src / f"{t}.png")
    Image.new("RGB", (40, 32)).save(src / "4.png")
    with pytest.raises(DataError) as err:
        load(tmp_path, source="images", path=str(src))
    assert_one_line(err, str(src / "4.png"), "mixed sizes")
    assert_nothing_left(tmp_path)


def test_frames_of_mixed_sizes_across_episodes_at_native_size(tmp_path):
    src = tmp_path / "eps"
    src.mkdir()
    np.savez(src / "0.npz", frames=np.zeros((5, 32, 32, 3), np.uint8))
    np.savez(src / "1.npz", frames=np.zeros((5, 24, 24, 3), np.uint8))
    with pytest.raises(DataError) as err:
        load(tmp_path, source="episodes", path=str(src), image_size=None)
    assert_one_line(err, str(src / "1.npz"), "mixed sizes")
    assert_nothing_left(tmp_path)


def test_nan_actions(tmp_path):
    src = tmp_path / "eps"
    src.mkdir()
    actions = np.zeros((5, 2), np.float32)
    actions[3, 1] = np.nan
    np.savez(src / "ep.npz", frames=np.zeros((6, 32, 32, 3), np.uint8), actions=actions)
    with pytest.raises(DataError) as err:
        load(tmp_path, source="episodes", path=str(src))
    assert_one_line(err, str(src / "ep.npz"), "NaN", "step 3")
    assert_nothing_left(tmp_path)


def test_out_of_range_actions(tmp_path):
    src = tmp_path / "eps"
    src.mkdir()
    for e in range(3):
        a = np.zeros((5, 2), np.float32)
        if e == 2:
            a[1, 0] = 1.5
        np.savez(src / f"ep{e}.npz", frames=np.zeros((6, 32, 32, 3), np.uint8), actions=a)
    with pytest.raises(DataError) as err:
        load(tmp_path, source="episodes", path=str(src), action_range=[-1, 1])
    assert_one_line(err, str(src / "ep2.npz"), "out of range", "data.action_range")
    assert_nothing_left(tmp_path)


def test_store_writer_rejects_out_of_range_and_cleans_up(tmp_path):
    ep = {"frames": np.zeros((4, 3, 8, 8), np.uint8), "actions": np.array([[0, 0], [2, 0], [0, 0], [0, 0]],
                                                                           np.float32)}
    spaces = {"velocity": {"field": "actions", "low": [-1, -1], "high": [1, 1]}}
    with pytest.raises(DataError) as err:
        write_store(tmp_path / "s", [("gen episode 0", ep)], name="x", source="test", actions=spaces)
    assert_one_line(err, "gen episode 0", "outside")
    assert list(tmp_path.iterdir()) == []


def make_store(tmp_path):
    out = tmp_path / "store"
    assert data_main(["make", "shapes", "--episodes", "4", "--length", "6", "--image-size", "32",
                      "--out", str(out)]) == 0
    return out


def test_manifest_hash_mismatch_after_a_file_changed(tmp_path):
    out = make_store(tmp_path)
    frames = np.load(out / "frames.npy", mmap_mode="r+")
    frames[2, 0, 5, 5] ^= 0xFF
    frames.flush()
    del frames
    with pytest.raises(DataError) as err:
        open_store(out)
    assert_one_line(err, str(out / "frames.npy"), "hash does not match")
    with pytest.raises(DataError):
        load(tmp_path, source="store", path=str(out))


def test_manifest_hash_mismatch_after_the_manifest_was_edited(tmp_path):
    out = make_store(tmp_path)
    man = json.loads((out / "manifest.json").read_text())
    man["actions"]["velocity"]["high"] = [2.0, 2.0]  # a silent rescale of every action
    (out / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(DataError) as err:
        open_store(out)
    assert_one_line(err, str(out / "manifest.json"), "content_hash does not match")


def test_truncated_store_file(tmp_path):
    out = make_store(tmp_path)
    data = (out / "agent.npy").read_bytes()
    (out / "agent.npy").write_bytes(data[:-16])
    with pytest.raises(DataError) as err:
        open_store(out)
    assert_one_line(err, str(out))


def test_missing_manifest(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(DataError) as err:
        open_store(tmp_path / "d")
    assert_one_line(err, "manifest.json", "zoo data make")


def test_unknown_key_names_its_path(tmp_path):
    with pytest.raises(ValueError) as err:
        load(tmp_path, source="shapes", episodse=3)
    assert "data.episodse" in str(err.value)


def test_windows_longer_than_episodes(tmp_path):
    with pytest.raises(DataError) as err:
        load_splits({"episodes": 3, "length": 4, "image_size": 32, "windows": WINDOWS}, frames=8, seed=0,
                    root=tmp_path)
    assert_one_line(err, "data.length", "8")


def test_too_few_episodes_to_split(tmp_path):
    with pytest.raises(DataError) as err:
        load(tmp_path, source="shapes", episodes=2, length=6)
    assert_one_line(err, "2 episode(s)", "data.episodes")
