"""The planning protocol (docs/design.md section 4, `planning/*`; paper Sec. 4.4, App. B.9) and `zoo plan`.

Per environment (shapes, pusht): fit the action adapter to the frozen IDM's latents on ~100 trajectories, jointly
finetune adapter and FDM (a copy: the trained model is untouched), then run MPPI episodes on each task with that
world model and, once per task and episode set (cached under .cache/planning), with the true simulator and with
uniformly random actions (the chance reference: what success needs no planning).

Logged: planning/success_<task>, planning/sim_success_<task> and planning/success_<task>_random_actions (% of
episodes), planning/coverage_pusht, planning/success (mean over tasks, %), planning/aggregate_norm (the mean over tasks
of success / the Simulator's success, %: the paper's Tab. 5 aggregate) and planning/aggregate_norm_random_actions (the
random policy's, the same way), planning/adapter_mse_<env>, planning/finetune_rec_<env>. A task on which the Simulator
never succeeds has no ratio and is left out of both aggregates.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
import time

import numpy as np
import torch
from omegaconf import OmegaConf

from components.lam import LAM
from registry import ConfigError, typed_config
from zoo import cache_dir
from zoo.analysis.chance import Chance
from zoo.atomic import atomic_write
from zoo.config import RunConfig, load_config
from zoo.data.feature_data import FeatureData
from zoo.metrics.family import EvalInputs, FamilyResult
from zoo.planning.adapter import ActionAdapter, AdapterConfig, fit_adapter
from zoo.planning.finetune import FinetuneConfig, finetune
from zoo.planning.model import LatentWorldModel
from zoo.planning.mppi import MPPI, MPPIConfig
from zoo.planning.tasks import TASKS, make_task

log = logging.getLogger("zoo.planning")
SIM_CACHE_VERSION = 1
RANDOM = "_random_actions"  # suffix of the random policy's reference metrics


@dataclasses.dataclass
class PlanConfig:
    tasks: list[str] = dataclasses.field(default_factory=lambda: ["shapes-reach", "shapes-push"])
    episodes: int = 100  # per task (VP²: 100 RoboSuite, 30 RoboDesk)
    steps: int = 15  # actions per episode
    episode_seed: int = 1000  # world seed of the planning episodes (the training data use data.seed)
    cost: str = "feature"  # feature | state | pixel (pixel needs a pixel decoder)
    pyramid: bool = True  # distance over pooled grids too (see model.pyramid_distance)
    adapter: AdapterConfig = dataclasses.field(default_factory=AdapterConfig)
    finetune: FinetuneConfig = dataclasses.field(default_factory=FinetuneConfig)
    mppi: MPPIConfig = dataclasses.field(default_factory=MPPIConfig)

    def __post_init__(self):
        for name in self.tasks:
            if name not in TASKS:
                raise ValueError(f"eval.planning.tasks: unknown task '{name}' (tasks: {', '.join(TASKS)})")
        if self.episodes < 1 or self.steps < 1:
            raise ValueError("eval.planning.episodes and eval.planning.steps must be >= 1")


def plan_config(run: RunConfig, **overrides) -> PlanConfig:
    """The run's planning config, with `overrides` (None: keep) applied (`zoo plan --tasks --episodes`)."""
    node = OmegaConf.merge(dataclasses.asdict(run.eval.families["planning"]),
                           {k: v for k, v in overrides.items() if v is not None})
    try:
        return typed_config(PlanConfig, node, "eval.planning")
    except ValueError as err:
        raise ConfigError(str(err)) from None


def _data(run: RunConfig, source: str, lam: LAM):
    """Feature windows of the environment's dataset at the model's resolution (pusht: the delta action space)."""
    if run.data.source == source and (source != "pusht" or run.data.action == "delta"):
        return FeatureData(run.data, run.dims.frames, run.seed, lam.encoder)
    other = load_config([f"data={source}", f"scale={run.scale}"]).data
    other = dataclasses.replace(other, image_size=run.data.image_size,  # the frozen encoder fixes the resolution
                                action="delta" if source == "pusht" else other.action)
    return FeatureData(other, run.dims.frames, run.seed, lam.encoder)


def adapt(lam: LAM, run: RunConfig, pc: PlanConfig, source: str, device) -> tuple[LatentWorldModel, dict]:
    """Adapter fit + joint finetuning on the first `adapter.trajectories` training episodes of `source`."""
    data = _data(run, source, lam)
    train = data.splits.train
    if train.actions is None:
        raise ConfigError(f"planning on {source}: its training windows have no actions to fit the adapter to")
    episodes = np.unique(train.episode)[:pc.adapter.trajectories]
    idx = np.flatnonzero(np.isin(train.episode, episodes))
    feats = data.batch("train", idx)
    actions = torch.as_tensor(train.actions[idx])
    model = copy.deepcopy(lam).to(device).eval()
    with torch.no_grad():
        z = torch.cat([model.latents(model.states(feats[i:i + 32].to(device))).cpu() for i in range(0, len(idx), 32)])
    # windows overlap: one (action, latent) pair per distinct transition, as the paper's 100 trajectories give 3400
    _, first = np.unique(train.frame_index[idx, :-1].reshape(-1), return_index=True)
    pairs_a, pairs_z = actions.flatten(0, 1)[first], z.flatten(0, 1)[first]
    torch.manual_seed(run.seed)
    adapter = ActionAdapter(actions.shape[-1], z.shape[-1], pc.adapter.hidden).to(device)
    mse = fit_adapter(adapter, pairs_a, pairs_z, pc.adapter, run.seed)
    losses = finetune(model, adapter, feats, actions, pc.finetune, run.loss, run.seed)
    info = {f"planning/adapter_mse_{source}": mse, f"planning/finetune_rec_{source}": losses["rec_loss"],
            f"planning/finetune_grid_{source}": losses["grid_loss"]}
    log.info("planning %s: adapter on %d trajectories (%d transitions), mse %.4g; finetuned %d steps, rec %.4g",
             source, len(episodes), len(first), mse, pc.finetune.steps, losses["rec_loss"])
    return LatentWorldModel(model, adapter, pc.cost, pc.pyramid, pc.mppi.context), info


def play(task, episode: int, planner: MPPI, cost_for, steps: int) -> dict[str, float]:
    """One episode of receding-horizon control: plan, execute `replan_every` actions, repeat."""
    frames, done = [task.reset(episode)], []
    planner.reset()
    plan, k = None, 0
    every = planner.cfg.replan_every
    for _ in range(steps):
        if plan is None or k == every:
            if plan is not None:
                planner.advance(every)
            plan, k = planner.plan(lambda a: cost_for(frames, done, a)), 0
        frames.append(task.step(plan[k].cpu().numpy()))
        done.append(plan[k].cpu())
        k += 1
    return task.result()


def model_episodes(task, wm: LatentWorldModel, pc: PlanConfig, episodes: int, seed: int, device) -> list[dict]:
    c = pc.mppi.context

    def cost_for(frames, done, actions):
        ctx = np.stack(frames[-c:])
        acts = torch.stack(done[-(len(ctx) - 1):]) if len(ctx) > 1 else torch.zeros(0, task.action_dim)
        return wm.cost(ctx, acts[None], actions)

    results = []
    for e in range(episodes):
        planner = MPPI(pc.mppi, task.action_dim, seed=seed * 100_003 + e, device=device)
        task.reset(e)
        wm.set_goal(task.goal_frame())
        results.append(play(task, e, planner, cost_for, pc.steps))
    return results


def _cached(kind: str, task, pc: PlanConfig, episodes: int, compute, **settings) -> list[dict]:
    """Model-independent episodes (the Simulator's, the random policy's), cached on disk per task and the settings
    they depend on."""
    key = json.dumps({"v": SIM_CACHE_VERSION, "task": task.key(), "episodes": episodes, "steps": pc.steps,
                      **settings}, sort_keys=True, default=str)
    path = cache_dir("planning") / f"{kind}-{task.name}-{hashlib.sha256(key.encode()).hexdigest()[:12]}.json"
    if path.exists():
        return json.loads(path.read_text())["results"]
    results = [compute(e) for e in range(episodes)]
    atomic_write(path, json.dumps({"key": json.loads(key), "results": results}))  # concurrent trials may race here
    return results


def simulator_episodes(task, pc: PlanConfig, episodes: int) -> list[dict]:
    """The same MPPI on the true simulator (true-state costs): the ceiling the aggregate is normalised by."""
    return _cached("sim", task, pc, episodes, lambda e: play(task, e, MPPI(pc.mppi, task.action_dim, seed=e),
                                                             lambda f, d, a: task.sim_cost(a), pc.steps),
                   mppi=dataclasses.asdict(pc.mppi))


def random_episodes(task, pc: PlanConfig, episodes: int) -> list[dict]:
    """Actions drawn uniformly from [-1, 1] each step: the chance reference for every success rate."""
    def episode(e: int) -> dict:
        rng = np.random.default_rng([task.seed, e])
        task.reset(e)
        for _ in range(pc.steps):
            task.step(rng.uniform(-1, 1, task.action_dim))
        return task.result()

    return _cached("random", task, pc, episodes, episode)


def planning_metrics(lam: LAM, run: RunConfig, device, pc: PlanConfig) -> dict[str, float]:
    """The whole protocol on a trained LAM whose run config is `run`: planning/*."""
    values: dict[str, float] = {}
    successes, sim_successes, random_successes = [], [], []
    models: dict[str, LatentWorldModel] = {}
    for name in pc.tasks:
        task = make_task(name, run.data, pc.episode_seed)
        if task.source not in models:
            models[task.source], info = adapt(lam, run, pc, task.source, device)
            values.update(info)
        start = time.time()
        res = model_episodes(task, models[task.source], pc, pc.episodes, run.seed, device)
        sim = simulator_episodes(task, pc, pc.episodes)
        rand = random_episodes(task, pc, pc.episodes)
        success, sim_success, random_success = (100 * float(np.mean([r["success"] for r in episodes]))
                                                for episodes in (res, sim, rand))
        values[f"planning/success_{name}"] = success
        values[f"planning/sim_success_{name}"] = sim_success
        values[f"planning/success_{name}{RANDOM}"] = random_success
        if "coverage" in res[0]:
            values[f"planning/coverage_{name}"] = 100 * float(np.mean([r["coverage"] for r in res]))
            values[f"planning/sim_coverage_{name}"] = 100 * float(np.mean([r["coverage"] for r in sim]))
        successes.append(success)
        sim_successes.append(sim_success)
        random_successes.append(random_success)
        log.info("planning %s: success %.1f%% (simulator %.1f%%, random actions %.1f%%) over %d episodes in %.0f s",
                 name, success, sim_success, random_success, pc.episodes, time.time() - start)
    values["planning/success"] = float(np.mean(successes))
    solvable = [i for i, sim in enumerate(sim_successes) if sim > 0]  # NaN when the Simulator solves no task
    for key, rates in (("planning/aggregate_norm", successes), (f"planning/aggregate_norm{RANDOM}", random_successes)):
        ratios = [rates[i] / sim_successes[i] for i in solvable]
        values[key] = 100 * float(np.mean(ratios)) if ratios else float("nan")
    return values


PLAN_MARGIN = 5.0  # success points above random: 10 episodes a task move success by 10 points a success


def planning_chance(key: str) -> Chance | None:
    """A task's success against the random policy's, up to the Simulator's; the aggregate against the random one's."""
    aggregate = Chance("planning/aggregate_norm", f"planning/aggregate_norm{RANDOM}", 100.0, PLAN_MARGIN)
    if key == "planning/aggregate_norm":
        return aggregate
    task = key.removeprefix("planning/success_")
    if task != key and not key.endswith(RANDOM):
        return Chance(key, f"{key}{RANDOM}", f"planning/sim_success_{task}", PLAN_MARGIN, aggregate)
    return None


def planning_references(key: str) -> tuple[str, ...]:
    """Beside a task's success: the random policy's and the Simulator's; beside the aggregate: the random one's."""
    if key == "planning/aggregate_norm":
        return (f"{key}{RANDOM}",)
    task = key.removeprefix("planning/success_")
    if task != key and not key.endswith(RANDOM):
        return (f"{key}{RANDOM}", f"planning/sim_success_{task}")
    return ()


@torch.enable_grad()  # it fits the adapter and finetunes a copy of the model
def planning_family(inputs: EvalInputs, pc: PlanConfig) -> FamilyResult:
    """Visual planning: MPPI with the model on shapes/Push-T tasks, success normalised by the Simulator's."""
    if inputs.run_config is None:
        return FamilyResult(notes=[("planning/*: not reported: planning needs the run's config (its data, loss and "
                                   "seed); run it through zoo train, zoo eval or zoo plan")])
    return FamilyResult(planning_metrics(inputs.lam, inputs.run_config, inputs.device, pc))
