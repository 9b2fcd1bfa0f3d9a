"""Windows, splits by episode, the store format, the CLI and the real data configs."""
import logging

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from zoo import CONF_DIR
from zoo.data import load_splits, open_store
from zoo.data.cli import main as data_main
from zoo.data.windows import split_episodes

TINY = {"source": "shapes", "image_size": 32, "episodes": 12, "length": 16,
        "windows": {"train": 48, "val": 16, "test": 16, "stride": 1}}


@pytest.fixture(scope="module")
def tiny_splits(tmp_path_factory):
    return load_splits(TINY, frames=4, seed=0, root=tmp_path_factory.mktemp("root"))


def test_window_counts_shapes_and_types(tiny_splits):
    for name, w in tiny_splits:
        n = TINY["windows"][name]
        assert len(w) == n and w.frame_index.shape == (n, 4)
        assert w.actions.shape == (n, 3, 2) and w.actions.dtype == np.float32
        assert np.abs(w.actions).max() <= 1
        assert w.action_labels.shape == (n, 3) and w.action_labels.min() >= 0
        assert w.frames(np.arange(3)).shape == (3, 4, 3, 32, 32)
        assert set(w.states) == {"agent", "block", "goal"} and w.states["agent"].shape == (n, 4, 2)


def test_windows_stay_inside_one_episode_and_splits_do_not_share_episodes(tiny_splits):
    store = tiny_splits.store
    seen = {}
    for name, w in tiny_splits:
        assert np.all(np.diff(w.frame_index, axis=1) == 1)
        lo, hi = store.offsets[w.episode], store.offsets[w.episode + 1]
        assert np.all(w.frame_index[:, 0] >= lo) and np.all(w.frame_index[:, -1] < hi)
        seen[name] = set(w.episode.tolist())
        assert seen[name] <= set(tiny_splits.episodes[name].tolist())
    assert not (seen["train"] & seen["val"]) and not (seen["train"] & seen["test"]) and not (seen["val"] & seen["test"])
    assert len(set(map(tuple, tiny_splits.train.frame_index))) == len(tiny_splits.train)  # sampled without replacement


def test_window_data_matches_the_store(tiny_splits):
    w, store = tiny_splits.val, tiny_splits.store
    i = 5
    fi = w.frame_index[i]
    np.testing.assert_array_equal(w.frames([i])[0], store.frames[fi])
    np.testing.assert_array_equal(w.actions[i], store.field("actions")[fi[:-1]])  # velocity space is [-1,1] already
    np.testing.assert_array_equal(w.states["agent"][i], store.field("agent")[fi])


def test_split_is_fixed_by_split_seed_not_the_trial_seed(tmp_path):
    a = load_splits(TINY, frames=4, seed=0, root=tmp_path)
    b = load_splits(TINY, frames=4, seed=1, root=tmp_path)
    np.testing.assert_array_equal(a.test.frame_index, b.test.frame_index)
    c = load_splits({**TINY, "split_seed": None}, frames=4, seed=1, root=tmp_path)
    d = load_splits({**TINY, "split_seed": 5}, frames=4, seed=0, root=tmp_path)
    assert not np.array_equal(a.episodes["test"], c.episodes["test"])  # split_seed null: the trial seed (1) picks
    assert not np.array_equal(a.episodes["test"], d.episodes["test"])


def test_fewer_windows_than_requested_takes_all_and_says_so(tmp_path, caplog):
    cfg = {**TINY, "episodes": 6, "length": 6, "windows": {"train": 1000, "val": 1000, "test": 1000, "stride": 2}}
    with caplog.at_level(logging.WARNING, logger="zoo.data"):
        s = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    assert len(s.train) == s.train.available == 2 * len(s.episodes["train"])  # starts 0 and 2 of 6 frames
    assert "fewer than the 1000 requested" in caplog.text


def test_stride(tmp_path):
    s = load_splits({**TINY, "windows": {"train": 10**6, "val": 10**6, "test": 10**6, "stride": 4}}, frames=4,
                    seed=0, root=tmp_path)
    assert np.all((s.train.frame_index[:, 0] - s.store.offsets[s.train.episode]) % 4 == 0)
    assert len(s.train) == 4 * len(s.episodes["train"])  # starts 0, 4, 8, 12 of 16 frames


def test_split_episodes_fractions():
    parts = split_episodes(10, [0.8, 0.1, 0.1], seed=0)
    assert [len(p) for p in parts] == [8, 1, 1]
    assert sorted(np.concatenate(parts).tolist()) == list(range(10))
    assert [len(p) for p in split_episodes(3, [48, 16, 16], seed=0)] == [1, 1, 1]
    assert [len(p) for p in split_episodes(5, [1, 1, 0], seed=0)][2] == 0


def test_on_demand_dataset_is_made_once_and_reused(tmp_path):
    a = load_splits(TINY, frames=4, seed=0, root=tmp_path)
    mtime = (a.store.path / "manifest.json").stat().st_mtime_ns
    b = load_splits(TINY, frames=4, seed=0, root=tmp_path)
    assert a.store.path == b.store.path and (b.store.path / "manifest.json").stat().st_mtime_ns == mtime
    other = load_splits({**TINY, "variant": "nuisance"}, frames=4, seed=0, root=tmp_path)
    assert other.store.path != a.store.path and other.store.content_hash != a.store.content_hash


def test_identical_content_gives_identical_hash(tmp_path):
    a = load_splits({**TINY, "cache_dir": str(tmp_path / "a")}, frames=4, seed=0, root=tmp_path)
    b = load_splits({**TINY, "cache_dir": str(tmp_path / "b")}, frames=4, seed=0, root=tmp_path)
    assert a.store.path != b.store.path and a.store.content_hash == b.store.content_hash


def test_cli_make_info_and_store_source(tmp_path, capsys):
    out = tmp_path / "ds"
    argv = ["make", "shapes", "--episodes", "5", "--length", "8", "--image-size", "32", "--out", str(out),
            "--variant", "nuisance", "--distractors", "1", "--seed", "3"]
    assert data_main(argv) == 0
    store = open_store(out)
    assert store.num_episodes == 5 and store.manifest["params"]["world"]["distractors"] == 1
    assert data_main(["info", str(out)]) == 0
    assert store.content_hash in capsys.readouterr().out
    assert data_main(argv) == 2  # exists
    err = capsys.readouterr().err
    assert "--force" in err and err.count("\n") == 1
    assert data_main(argv + ["--force"]) == 0
    s = load_splits({"source": "store", "path": str(out), "windows": {"train": 4, "val": 2, "test": 2}}, frames=4,
                    seed=0, root=tmp_path)
    assert s.store.content_hash == store.content_hash
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_cli_import_images(tmp_path, capsys):
    from PIL import Image

    src = tmp_path / "frames"
    for e in range(2):
        (src / f"ep{e}").mkdir(parents=True)
        for t in range(5):
            Image.new("RGB", (48, 40), (40 * t, 20 * e, 0)).save(src / f"ep{e}" / f"{t}.png")
    assert data_main(["make", "images", "--src", str(src), "--out", str(tmp_path / "ds"), "--image-size", "16"]) == 0
    store = open_store(tmp_path / "ds")
    assert store.num_episodes == 2 and store.resolution == (16, 16) and store.manifest["source"].startswith("images")
    assert data_main(["make", "videos", "--out", str(tmp_path / "v")]) == 2
    assert "--src" in capsys.readouterr().err


def compose_data(name, **overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("config", overrides=[f"data={name}", "scale=tiny"] +
                      [f"data.{k}={v}" for k, v in overrides.items()])
    return cfg


@pytest.mark.parametrize("name", ["shapes", "shapes_nuisance"])
def test_real_configs_load(tmp_path, name):
    cfg = compose_data(name, image_size=32, episodes=6, length=8, **{"windows.train": 8, "windows.val": 4,
                                                                      "windows.test": 4})
    s = load_splits(cfg.data, frames=4, seed=cfg.seed, root=tmp_path)
    assert len(s.train) == 8 and s.store.resolution == (32, 32)
    assert s.store.manifest["params"]["variant"] == ("nuisance" if "nuisance" in name else "clean")


@pytest.mark.parametrize("name", ["pusht", "videos", "images", "episodes", "lerobot"])
def test_every_data_config_is_valid(name):
    from zoo.data import data_config

    cfg = compose_data(name)
    typed = data_config(cfg.data)
    assert typed.source == name and typed.name == name
    assert OmegaConf.select(cfg, "data.windows.train") is not None
