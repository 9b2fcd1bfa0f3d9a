"""The built-in shapes world: determinism, actions explain motion, nuisance leaves the dynamics alone."""
import numpy as np
import pytest

from zoo.data.world import DIRECTIONS, UNIT, World, WorldConfig, dynamics, generate


def episodes(n=6, seed=0, **kw):
    kw = {"image_size": 32, "length": 16, **kw}
    variant = kw.pop("variant", "clean")
    return list(generate(WorldConfig.from_variant(variant, **kw), n, seed))


def stack(eps, key):
    return np.stack([e[key] for e in eps])


def test_same_seed_same_episodes_different_seed_differs():
    a, b, c = episodes(seed=3), episodes(seed=3), episodes(seed=4)
    for key in a[0]:
        np.testing.assert_array_equal(stack(a, key), stack(b, key))
    assert not np.array_equal(stack(a, "frames"), stack(c, "frames"))
    assert not np.allclose(stack(a, "agent"), stack(c, "agent"))


def test_episode_depends_only_on_seed_and_index():
    few, many = episodes(n=2, seed=1), episodes(n=5, seed=1)
    np.testing.assert_array_equal(few[1]["frames"], many[1]["frames"])
    short = episodes(n=2, seed=1, length=8)  # a prefix of the longer episode
    np.testing.assert_array_equal(short[1]["agent"], few[1]["agent"][:8])


def test_stored_fields_and_shapes():
    e = episodes(n=1)[0]
    assert e["frames"].shape == (16, 3, 32, 32) and e["frames"].dtype == np.uint8
    assert e["actions"].shape == (16, 2) and np.all(np.abs(e["actions"]) <= 1)
    assert e["agent"].shape == (16, 2) and e["block"].shape == (16, 2) and e["goal"].shape == (16, 4)
    assert e["action_labels"][-1] == -1 and set(e["action_labels"][:-1]) <= set(range(len(DIRECTIONS)))


def r_squared(actions, displacement):
    X = np.c_[actions, np.ones(len(actions))]
    coef, *_ = np.linalg.lstsq(X, displacement, rcond=None)
    res = displacement - X @ coef
    return 1 - (res ** 2).sum() / ((displacement - displacement.mean(0)) ** 2).sum()


@pytest.mark.parametrize("length", [16, 200])
def test_agent_displacement_is_explained_by_the_action(length):
    eps = episodes(n=12, length=length)
    a = np.concatenate([e["actions"][:-1] for e in eps])
    d = np.concatenate([np.diff(e["agent"], axis=0) for e in eps])
    assert r_squared(a, d) > 0.95


def test_the_block_gets_pushed():
    eps = episodes(n=12)
    moved = [np.linalg.norm(e["block"][-1] - e["block"][0]) > 0.02 for e in eps]
    assert sum(moved) >= 2


def test_exploration_covers_the_arena():
    pos = np.concatenate([e["agent"] for e in episodes(n=30, length=32)])
    hist, *_ = np.histogram2d(pos[:, 0], pos[:, 1], bins=4, range=[[0, 1], [0, 1]])
    assert (hist > 0).all()


def test_nuisance_changes_frames_not_trajectories():
    clean, noisy = episodes(seed=2), episodes(seed=2, variant="nuisance")
    for key in ("actions", "agent", "block", "goal", "action_labels"):
        np.testing.assert_array_equal(stack(clean, key), stack(noisy, key))
    assert not np.array_equal(stack(clean, "frames"), stack(noisy, "frames"))


@pytest.mark.parametrize("knob,value", [("distractors", 3), ("texture", 0.5), ("color_drift", 0.5),
                                        ("flicker", 0.2), ("jitter", 0.03)])
def test_each_knob_alone_changes_frames_only(knob, value):
    clean, knobbed = episodes(n=2), episodes(n=2, **{knob: value})
    np.testing.assert_array_equal(stack(clean, "agent"), stack(knobbed, "agent"))
    assert not np.array_equal(stack(clean, "frames"), stack(knobbed, "frames"))


def test_simulator_same_actions_same_trajectory_under_nuisance():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, 2))
    runs = {}
    for variant in ("clean", "nuisance"):
        w = World(WorldConfig.from_variant(variant, image_size=32))
        w.reset(seed=5, episode=1)
        traj, frames = [], []
        for a in actions:
            frames.append(w.step(a))
            traj.append(w.get_state()["agent"])
        runs[variant] = (np.array(traj), np.array(frames))
    np.testing.assert_array_equal(runs["clean"][0], runs["nuisance"][0])
    assert not np.array_equal(runs["clean"][1], runs["nuisance"][1])


def test_simulator_matches_dataset_and_restores_state():
    cfg = WorldConfig(image_size=32, length=12)
    e = next(generate(cfg, 1, seed=7))
    w = World(cfg)
    first = w.reset(seed=7, episode=0)
    np.testing.assert_array_equal(first, e["frames"][0])
    for t in range(5):
        frame = w.step(e["actions"][t])
    np.testing.assert_allclose(w.get_state()["agent"], e["agent"][5], atol=1e-6)
    np.testing.assert_array_equal(frame, e["frames"][5])
    saved = w.get_state()
    after = w.step([1.0, 0.0])
    w.set_state(saved)
    np.testing.assert_array_equal(w.step([1.0, 0.0]), after)


def test_discrete_mode_uses_four_unit_directions():
    e = episodes(n=3, action_mode="discrete")
    a = np.concatenate([x["actions"][:-1] for x in e])
    labels = np.concatenate([x["action_labels"][:-1] for x in e])
    np.testing.assert_array_equal(a, UNIT[labels].astype(np.float32))
    assert len(set(labels)) >= 3


def test_agent_is_visible_at_32px():
    e = episodes(n=1)[0]
    f = e["frames"][0].astype(int)
    red = (f[0] > 150) & (f[1] < 100) & (f[2] < 100)
    assert red.sum() >= 12  # a disc about 5 px across


def test_block_stops_at_walls_and_agent_stays_inside():
    cfg = WorldConfig()
    agent, block = np.array([[0.5, 0.5]]), np.array([[0.5 + cfg.agent_radius + cfg.block_half + 0.01, 0.5]])
    for _ in range(40):
        agent, block = dynamics(cfg, agent, block, np.array([[1.0, 0.0]]))
    assert block[0, 0] == pytest.approx(1 - cfg.block_half)
    assert agent[0, 0] <= 1 - cfg.block_half * 2 - cfg.agent_radius + 1e-6


def test_bad_world_config():
    from zoo.data import DataError

    with pytest.raises(DataError, match="image_size"):
        WorldConfig(image_size=512)
    with pytest.raises(DataError, match="variant"):
        WorldConfig.from_variant("foggy")
