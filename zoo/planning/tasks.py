"""Planning tasks: the built-in world (reach a goal position, push the block to a goal) and Push-T.

Each task owns its simulator, renders frames at the model's resolution, gives a goal image, scores the final state
and has a true-dynamics cost for the Simulator baseline (MPPI on cloned simulator states).

Goals and thresholds (our choices):
- shapes-reach: the agent's goal is the world's goal[0:2], pulled to within REACH_RANGE of the start so it can be
  reached in 15 steps (the agent moves at most 0.05 per axis per step); success: agent within REACH_TOL.
- shapes-push: the block's goal is the world's goal[2:4], pulled to within PUSH_RANGE of the block; success: block
  within PUSH_TOL. The goal image shows the agent just behind the block, where a straight push leaves it.
- pusht: the T starts at its goal pose perturbed by up to PUSHT_SHIFT px and PUSHT_TURN rad; success: final
  coverage of the goal zone above PUSHT_SUCCESS (gym-pusht's own threshold is 0.95 for 300-step episodes).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from registry import ConfigError, closest, require
from zoo.data import world as W
from zoo.data.sources import DataConfig

REACH_RANGE, REACH_TOL = 0.4, 0.05
PUSH_RANGE, PUSH_TOL = 0.2, 0.05
PUSHT_SHIFT, PUSHT_TURN, PUSHT_SUCCESS = 25.0, 0.3, 0.8


def _pull(start: np.ndarray, target: np.ndarray, reach: float) -> np.ndarray:
    d = target - start
    n = np.linalg.norm(d)
    return start + d * min(1.0, reach / max(n, 1e-9))


class ShapesTask:
    """Shared by reach and push: a World, its goal, batched true dynamics from the current state."""

    name = ""
    source = "shapes"
    action_dim = 2

    def __init__(self, world_cfg: W.WorldConfig, seed: int):
        self.cfg, self.seed = world_cfg, int(seed)
        self.world = W.World(world_cfg)

    def key(self) -> dict:
        return {"task": self.name, "world": dataclasses.asdict(self.cfg), "seed": self.seed,
                "tol": [REACH_RANGE, REACH_TOL, PUSH_RANGE, PUSH_TOL]}

    def reset(self, episode: int) -> np.ndarray:
        frame = self.world.reset(self.seed, episode)
        self.goal_agent, self.goal_block = self._goal()
        return frame

    def step(self, action) -> np.ndarray:
        return self.world.step(np.clip(np.asarray(action, np.float64), -1, 1))

    def goal_frame(self) -> np.ndarray:
        saved = self.world.get_state()
        self.world.set_state({**saved, "agent": self.goal_agent, "block": self.goal_block})
        frame = self.world.render()
        self.world.set_state(saved)
        return frame

    def rollout(self, actions: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """True agent and block positions (N,H,2) for action sequences (N,H,2) from the current state."""
        a = actions.detach().cpu().double().numpy()
        n, h = a.shape[:2]
        agent, block = np.repeat(self.world.agent[None], n, 0), np.repeat(self.world.block[None], n, 0)
        agents, blocks = np.empty((n, h, 2)), np.empty((n, h, 2))
        for t in range(h):
            agent, block = W.dynamics(self.cfg, agent, block, a[:, t])
            agents[:, t], blocks[:, t] = agent, block
        return agents, blocks


class ShapesReach(ShapesTask):
    name = "shapes-reach"

    def _goal(self):
        r = self.cfg.agent_radius
        agent = np.clip(_pull(self.world.agent, self.world.goal[0:2], REACH_RANGE), r, 1 - r)
        return agent, self.world.block.copy()

    def sim_cost(self, actions: torch.Tensor) -> torch.Tensor:
        agents, _ = self.rollout(actions)
        return torch.from_numpy(np.linalg.norm(agents - self.goal_agent, axis=-1).mean(1))

    def result(self) -> dict[str, float]:
        return {"success": float(np.linalg.norm(self.world.agent - self.goal_agent) < REACH_TOL)}


class ShapesPush(ShapesTask):
    name = "shapes-push"

    def _goal(self):
        r, h = self.cfg.agent_radius, self.cfg.block_half
        block = self.world.block
        goal = np.clip(_pull(block, self.world.goal[2:4], PUSH_RANGE), h + 0.02, 1 - h - 0.02)
        direction = (goal - block) / max(np.linalg.norm(goal - block), 1e-9)
        agent = np.clip(goal - direction * (r + h + 0.01), r, 1 - r)
        return agent, goal

    def sim_cost(self, actions: torch.Tensor) -> torch.Tensor:
        agents, blocks = self.rollout(actions)
        # the small agent-to-block term gets the agent to the block before any push lowers the main term
        cost = np.linalg.norm(blocks - self.goal_block, axis=-1) + 0.1 * np.linalg.norm(agents - blocks, axis=-1)
        return torch.from_numpy(cost.mean(1))

    def result(self) -> dict[str, float]:
        return {"success": float(np.linalg.norm(self.world.block - self.goal_block) < PUSH_TOL)}


class PushT:
    """gym-pusht: actions are moves of the agent's target, [-1,1] x max_delta px (the data's `delta` space)."""

    name = "pusht"
    source = "pusht"
    action_dim = 2

    def __init__(self, image_size: int, seed: int, max_delta: float = 40.0):
        from zoo.data.pusht import make_env

        PushTEnv = require("gym_pusht.envs.pusht", "pusht", "the Push-T data and tasks").PushTEnv

        self.image_size, self.seed, self.max_delta = image_size, int(seed), max_delta
        self.env = make_env(image_size)
        self.sim = PushTEnv(obs_type="state")  # no rendering: the Simulator baseline's rollouts
        self.sim.reset(seed=0)

    def key(self) -> dict:
        return {"task": self.name, "image_size": self.image_size, "seed": self.seed, "max_delta": self.max_delta,
                "tol": [PUSHT_SHIFT, PUSHT_TURN, PUSHT_SUCCESS]}

    def reset(self, episode: int) -> np.ndarray:
        rng = np.random.default_rng([self.seed, int(episode)])
        self.env.reset(seed=int(episode))
        goal = np.asarray(self.env.goal_pose, np.float64)
        block = goal + np.array([*rng.uniform(-PUSHT_SHIFT, PUSHT_SHIFT, 2), rng.uniform(-PUSHT_TURN, PUSHT_TURN)])
        angle = rng.uniform(0, 2 * np.pi)
        agent = np.clip(block[:2] + rng.uniform(70, 100) * np.array([np.cos(angle), np.sin(angle)]), 30, 482)
        self.start = np.concatenate([agent, block])
        self._goal_frame = self._frame(self.env.reset(options={"reset_to_state": np.concatenate([agent, goal])})[0])
        obs, _ = self.env.reset(options={"reset_to_state": self.start})
        return self._frame(obs)

    @staticmethod
    def _frame(obs) -> np.ndarray:
        return np.ascontiguousarray(obs["pixels"].transpose(2, 0, 1))

    def _target(self, env, action) -> np.ndarray:
        return np.clip(np.asarray(env.agent.position) + np.clip(action, -1, 1) * self.max_delta, 0, 512)

    def step(self, action) -> np.ndarray:
        obs, *_ = self.env.step(self._target(self.env, np.asarray(action, np.float64)))
        return self._frame(obs)

    def goal_frame(self) -> np.ndarray:
        return self._goal_frame

    def sim_cost(self, actions: torch.Tensor) -> torch.Tensor:
        """Mean over the horizon of 1 - coverage plus a small agent-to-block term (so the agent first goes to the T),
        each sample from a copy of the real env's bodies."""
        src, sim = self.env, self.sim
        state = [(b.position, b.velocity, b.angle, b.angular_velocity) for b in (src.agent, src.block)]
        a = actions.detach().cpu().double().numpy()
        cost = np.zeros(len(a))
        for i, seq in enumerate(a):
            for body, (p, v, ang, w) in zip((sim.agent, sim.block), state):
                body.position, body.velocity, body.angle, body.angular_velocity = p, v, ang, w
            for act in seq:
                sim.step(self._target(sim, act))
                cost[i] += 1 - sim._get_coverage() + 0.5 * np.linalg.norm(sim.agent.position - sim.block.position) / 512
        return torch.from_numpy(cost / a.shape[1])

    def result(self) -> dict[str, float]:
        coverage = float(self.env._get_coverage())
        return {"success": float(coverage > PUSHT_SUCCESS), "coverage": coverage}


TASKS = ("shapes-reach", "shapes-push", "pusht")


def make_task(name: str, data: DataConfig, seed: int):
    """A task at the model's image size; shapes tasks use the training data's world settings (variant, knobs)."""
    if name == "pusht":
        return PushT(int(data.image_size), seed)
    if name not in TASKS:
        raise ConfigError(f"unknown planning task '{name}': {closest(name, TASKS)}")
    if data.action_mode != "continuous":
        raise ConfigError("planning needs continuous actions: set data.action_mode=continuous")
    knobs = {k: v for k, v in dataclasses.asdict(data.knobs).items() if v is not None}
    wcfg = W.WorldConfig.from_variant(data.variant, image_size=int(data.image_size), **knobs)
    return (ShapesReach if name == "shapes-reach" else ShapesPush)(wcfg, seed)
