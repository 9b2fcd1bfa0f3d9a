"""Visual planning (zoo/planning): MPPI, the Simulator baseline, adapter, finetuning, the world model, `zoo plan`."""
import dataclasses

import mlflow
import numpy as np
import pytest
import torch

from registry import ConfigError
from zoo.config import build_lam
from zoo.data import DataConfig
from zoo.planning.adapter import ActionAdapter, AdapterConfig, fit_adapter
from zoo.planning.finetune import FinetuneConfig, finetune
from zoo.planning.model import LatentWorldModel, pyramid_distance
from zoo.planning.mppi import MPPI, MPPIConfig
from zoo.planning.run import PlanConfig, plan_config, play, random_episodes, simulator_episodes
from zoo.planning.tasks import ShapesReach, make_task

SHAPES = DataConfig(image_size=32, variant="clean", action_mode="continuous")


def test_mppi_reaches_the_goal_of_a_linear_system_with_a_quadratic_cost():
    B = torch.tensor([[0.08, 0.02], [-0.03, 0.06]])  # coupled, non-identity input matrix
    x, goal = torch.tensor([0.9, -0.7]), torch.tensor([-0.4, 0.5])

    def cost(actions):  # x_{t+1} = x_t + B a_t, cost = sum_t |x_t - goal|^2, vectorised over the N samples
        xs = x + torch.cumsum(actions @ B.T, dim=1)
        return (xs - goal).pow(2).sum(-1).sum(-1)

    planner = MPPI(MPPIConfig(horizon=8, samples=128), action_dim=2, seed=0)
    start = float((x - goal).norm())
    for _ in range(40):
        a = planner.plan(cost)[0]
        assert a.abs().max() <= 1
        x = x + B @ a
        planner.advance()
    assert float((x - goal).norm()) < 0.05 * start


def test_mppi_noise_is_correlated_in_time_and_keeps_its_std():
    noise = MPPI(MPPIConfig(samples=4000, horizon=10, noise_beta=0.8, noise_std=0.5), 2).noise()
    assert noise.shape == (4000, 10, 2)
    lag1 = torch.corrcoef(torch.stack([noise[:, 5, 0], noise[:, 6, 0]]))[0, 1]
    assert lag1 > 0.6
    assert abs(float(noise[:, -1].std()) - 0.5) < 0.08  # stationary std after the filter's warm-up
    white = MPPI(MPPIConfig(samples=4000, noise_beta=0.0), 2).noise()
    assert abs(float(torch.corrcoef(torch.stack([white[:, 5, 0], white[:, 6, 0]]))[0, 1])) < 0.1


def test_mppi_config_rejects_bad_values():
    with pytest.raises(ValueError, match="replan_every"):
        MPPIConfig(horizon=3, replan_every=4)
    with pytest.raises(ValueError, match="noise_beta"):
        MPPIConfig(noise_beta=1.0)


def test_simulator_mppi_succeeds_on_at_least_90_percent_of_reach_episodes():
    task = ShapesReach(make_task("shapes-reach", SHAPES, 1000).cfg, seed=1000)
    for mppi in (MPPIConfig(), MPPIConfig(samples=32)):  # the paper's settings and the cpu scale's
        results = [play(task, e, MPPI(mppi, 2, seed=e), lambda f, d, a: task.sim_cost(a), 15) for e in range(20)]
        assert np.mean([r["success"] for r in results]) >= 0.9
    # and the random-action reference mostly does not: the success check is not trivially true
    assert np.mean([r["success"] for r in random_episodes(task, PlanConfig(), 20)]) < 0.3


def test_push_goal_image_shows_the_block_at_its_goal():
    task = make_task("shapes-push", SHAPES, 1000)
    start = task.reset(0)
    goal = task.goal_frame()
    assert goal.shape == start.shape == (3, 32, 32) and not np.array_equal(goal, start)
    assert np.allclose(task.world.block, task.world.get_state()["block"])  # rendering the goal restored the state
    assert task.result()["success"] == 0.0  # the goal is never where the block starts


def test_adapter_learns_a_map_from_actions_to_latents():
    torch.manual_seed(0)
    a = torch.rand(400, 2) * 2 - 1
    z = torch.stack([a[:, 0] * 2, a[:, 1] - a[:, 0], torch.sin(2 * a[:, 1]), a.pow(2).sum(-1)], -1)
    adapter = ActionAdapter(2, 4, 64)
    with torch.no_grad():
        before = float(((adapter(a) - z) ** 2).mean())
    mse = fit_adapter(adapter, a, z, AdapterConfig(hidden=64, epochs=30, batch_size=10, lr=0.05))
    assert mse < 0.05 * before and mse < 0.02


def _tiny_lam(tiny, *overrides):
    cfg = tiny(*overrides)
    torch.manual_seed(0)
    return cfg, build_lam(cfg).eval()


def test_finetune_trains_only_the_adapter_and_fdm_and_lowers_the_loss(tiny):
    from components.losses import LossConfig

    _, lam = _tiny_lam(tiny)
    feats = torch.randn(6, 4, lam.dims.patches, lam.dims.feat)
    actions = torch.rand(6, 3, 2) * 2 - 1
    adapter = ActionAdapter(2, lam.dims.latent, 32)
    frozen = {k: v.clone() for k, v in lam.state_dict().items() if not k.startswith("fdm.")}
    fdm_before = {k: v.clone() for k, v in lam.fdm.state_dict().items()}
    ft = FinetuneConfig(steps=1, lr=1e-3, batch_size=6)
    first = finetune(lam, adapter, feats, actions, ft, LossConfig(), seed=0)
    ft.steps = 150
    last = finetune(lam, adapter, feats, actions, ft, LossConfig(), seed=0)
    total = lambda d: 2.0 * d["rec_loss"] + 0.05 * d["grid_loss"]  # LossConfig's lambda_r, lambda_g
    assert total(last) < 0.9 * total(first)
    for k, v in lam.state_dict().items():
        if k in frozen:
            torch.testing.assert_close(v, frozen[k], rtol=0, atol=0, msg=k)
    assert any(not torch.equal(v, fdm_before[k]) for k, v in lam.fdm.state_dict().items())


def test_world_model_rolls_out_past_the_training_window_and_costs_each_sample(tiny):
    cfg, lam = _tiny_lam(tiny, "+fdm.zero_out=false")  # an untrained zero-init head would ignore the actions
    wm = LatentWorldModel(lam, ActionAdapter(2, lam.dims.latent, 16), "feature", context=3)
    task = make_task("shapes-reach", cfg.data, 1000)
    frames = np.stack([task.reset(0), task.step([1.0, 0.0])])
    wm.set_goal(task.goal_frame())
    actions = torch.rand(5, 6, 2) * 2 - 1  # 1 + 6 transitions > the 3-state window: it slides
    s_hat, _ = wm.predict(frames, torch.tensor([[[1.0, 0.0]]]), actions)
    assert s_hat.shape == (5, 6, lam.dims.patches, lam.dims.state)
    cost = wm.cost(frames, torch.tensor([[[1.0, 0.0]]]), actions)
    assert cost.shape == (5,) and torch.isfinite(cost).all() and cost.std() > 0


def test_pyramid_distance_has_a_slope_where_the_full_grid_is_flat():
    goal = torch.zeros(16, 1)
    goal[0] = 1.0  # a blob in the corner patch of a 4x4 grid
    near, far = torch.zeros(16, 1), torch.zeros(16, 1)
    near[1], far[15] = 1.0, 1.0  # neither overlaps the goal
    flat = [float(pyramid_distance(x, goal, 4, levels=False)) for x in (near, far)]
    assert flat[0] == flat[1]
    assert float(pyramid_distance(near, goal, 4)) < float(pyramid_distance(far, goal, 4))


def test_bad_planning_config_is_a_one_line_error(tiny):
    cfg = tiny()
    with pytest.raises(ConfigError, match="unknown task 'shapes-rech'"):
        plan_config(cfg, tasks=["shapes-rech"])
    with pytest.raises(ConfigError, match="eval.planning"):
        plan_config(cfg, mppi={"horizn": 3})
    _, lam = _tiny_lam(tiny)
    with pytest.raises(ConfigError, match="use cost=feature"):
        LatentWorldModel(lam, ActionAdapter(2, lam.dims.latent, 8), "pixel")
    with pytest.raises(ConfigError, match="continuous"):
        make_task("shapes-push", dataclasses.replace(SHAPES, action_mode="discrete"), 0)
    assert isinstance(plan_config(cfg), PlanConfig) and plan_config(cfg).episodes == 2  # the tiny scale's


def test_simulator_and_random_action_references_are_cached(tiny, monkeypatch):
    pc = PlanConfig(episodes=2, steps=2, mppi=MPPIConfig(horizon=2, samples=4, temperature=0.123))
    task = make_task("shapes-push", SHAPES, 1000)
    first, chance = simulator_episodes(task, pc, 2), random_episodes(task, pc, 2)
    assert len(chance) == 2 and all(r["success"] in (0.0, 1.0) for r in chance)
    monkeypatch.setattr(task, "sim_cost", lambda a: pytest.fail("the cached baseline was recomputed"))
    monkeypatch.setattr(task, "step", lambda a: pytest.fail("the cached random episodes were replayed"))
    assert simulator_episodes(task, pc, 2) == first and random_episodes(task, pc, 2) == chance


def test_pusht_task_steps_scores_coverage_and_clones_the_simulator():
    pytest.importorskip("gym_pusht")
    task = make_task("pusht", DataConfig(image_size=32), 1000)
    frame = task.reset(0)
    assert frame.shape == (3, 32, 32) and task.goal_frame().shape == (3, 32, 32)
    before = task.result()
    assert 0 <= before["coverage"] <= 1 and before["success"] in (0.0, 1.0)
    agent = np.asarray(task.env.agent.position).copy()
    cost = task.sim_cost(torch.rand(3, 2, 2) * 2 - 1)
    assert cost.shape == (3,) and torch.all((cost >= 0) & (cost <= 1 + 0.5 * 2 ** 0.5))  # 1 - coverage + shaping
    assert np.allclose(task.env.agent.position, agent)  # the real env is untouched by the rollouts
    task.step([1.0, 0.0])
    assert task.env.agent.position[0] > agent[0]


@pytest.mark.slow
def test_tiny_end_to_end_planning_logs_planning_success_to_mlflow(tiny, tmp_path):
    from zoo.cli import main
    from zoo.store.tracker import MlflowTracker
    from zoo.train import train

    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cfg = tiny(f"train.run_dir={tmp_path / 'run'}", "eval.metrics=[planning]", "train.steps=4")
    result = train(cfg, MlflowTracker(store), progress=False)
    metrics = mlflow.MlflowClient(store).get_run(result.run_id).data.metrics
    for key in ("planning/success", "planning/success_shapes-reach", "planning/success_shapes-push",
                "planning/sim_success_shapes-reach", "planning/success_shapes-reach_random_actions",
                "planning/aggregate_norm_random_actions", "planning/adapter_mse_shapes"):
        assert key in metrics, key
    assert 0 <= metrics["planning/success"] <= 100
    # `zoo plan RUN_ID` reloads the run from MLflow and logs into it
    assert main(["plan", result.run_id, "--task", "shapes-reach", "--episodes", "1", "--tracking-uri", store]) == 0
    history = mlflow.MlflowClient(store).get_metric_history(result.run_id, "planning/success_shapes-reach")
    assert len(history) == 2
    assert main(["plan", "no-such-run", "--tracking-uri", store]) == 2
