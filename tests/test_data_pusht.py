"""Push-T generated locally with gym-pusht."""
import numpy as np
import pytest

pytest.importorskip("gym_pusht", reason="gym-pusht is not installed (pip install gym-pusht)")

from zoo.data import load_splits
from zoo.data.pusht import PushTConfig, generate


def test_two_short_episodes():
    cfg = PushTConfig(image_size=32, length=16)
    eps = list(generate(cfg, 2, seed=0))
    assert len(eps) == 2
    moved = []
    for e in eps:
        assert e["frames"].shape == (16, 3, 32, 32) and e["frames"].dtype == np.uint8
        assert e["actions"].shape == (16, 2) and e["actions_delta"].shape == (16, 2)
        assert e["agent"].shape == (16, 2) and e["block"].shape == (16, 3) and e["coverage"].shape == (16, 1)
        a, d = e["actions"][:-1], e["actions_delta"][:-1]
        assert a.min() >= 0 and a.max() <= 512
        assert np.abs(d).max() <= cfg.max_delta
        np.testing.assert_allclose(a - d, e["agent"][:-1], atol=1e-3)  # delta is relative to the agent
        assert np.all((e["coverage"] >= 0) & (e["coverage"] <= 1))
        assert e["frames"].std() > 0
        moved.append(np.linalg.norm(e["block"][-1, :2] - e["block"][0, :2]) > 1.0
                     or abs(e["block"][-1, 2] - e["block"][0, 2]) > 0.01)
    assert any(moved)


def test_deterministic_per_seed():
    cfg = PushTConfig(image_size=32, length=6)
    a, b = list(generate(cfg, 1, seed=3)), list(generate(cfg, 1, seed=3))
    np.testing.assert_array_equal(a[0]["frames"], b[0]["frames"])
    np.testing.assert_array_equal(a[0]["actions"], b[0]["actions"])


def test_pusht_windows_scale_actions(tmp_path):
    cfg = {"source": "pusht", "name": "pusht", "episodes": 3, "length": 8, "image_size": 32, "action": "delta",
           "windows": {"train": 5, "val": 2, "test": 2}}
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    assert splits.train.actions.shape == (5, 3, 2)
    assert np.abs(splits.train.actions).max() <= 1.0
    assert set(splits.train.states) >= {"agent", "block", "coverage", "goal"}
