"""Push-T episodes generated locally with the `gym-pusht` simulator (pymunk physics, headless pygame rendering).

The agent (a disc) is driven by absolute position targets in the 512x512 arena (the env's PD controller follows
them); the scripted exploratory policy picks random waypoints near the T block, most of them on the far side of the
block from the agent, so the agent crosses the block and contacts happen. Stored per frame: pixels, the absolute
target `actions` (0..512), the same action as a delta from the agent's position `actions_delta` (+-max_delta), the
direction bin of the delta, the agent position, the block pose (x, y, angle), the goal pose and the goal coverage.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator

import numpy as np

from registry import require
from zoo.data.errors import DataError
from zoo.data.world import direction_labels

VERSION = 1
ARENA = 512.0


@dataclasses.dataclass
class PushTConfig:
    image_size: int = 64  # the env renders 512x512 and resizes to this
    length: int = 32  # frames per episode
    max_delta: float = 40.0  # largest |target - agent| per axis, in arena px
    near: float = 100.0  # waypoints lie within this distance of the block
    push_prob: float = 0.7  # chance a waypoint is on the far side of the block (so the agent crosses it)
    noise: float = 4.0  # target noise std, arena px

    def __post_init__(self):
        if not 16 <= self.image_size <= 512:
            raise DataError(f"data.image_size={self.image_size}: Push-T renders 16..512 px; pick one in range")
        if self.length < 2:
            raise DataError(f"data.length={self.length}: episodes need at least 2 frames")


def action_spaces(cfg: PushTConfig) -> dict:
    d = float(cfg.max_delta)
    return {"absolute": {"field": "actions", "low": [0.0, 0.0], "high": [ARENA, ARENA], "names": ["x", "y"]},
            "delta": {"field": "actions_delta", "low": [-d, -d], "high": [d, d], "names": ["dx", "dy"]}}


def make_env(image_size: int):
    """The raw PushTEnv (no TimeLimit wrapper: our episodes have their own length)."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless: no display needed
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    PushTEnv = require("gym_pusht.envs.pusht", "pusht", "the Push-T data and tasks").PushTEnv
    return PushTEnv(obs_type="pixels_agent_pos", render_mode="rgb_array",
                    observation_width=image_size, observation_height=image_size)


class _Policy:
    def __init__(self, cfg: PushTConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.wp = None
        self.timer = 0

    def __call__(self, agent: np.ndarray, block: np.ndarray) -> np.ndarray:
        cfg, rng = self.cfg, self.rng
        if self.wp is None or self.timer <= 0 or np.linalg.norm(self.wp - agent) < 12.0:
            if rng.random() < cfg.push_prob:  # beyond the block as seen from the agent: the path crosses it
                away = block - agent
                away /= max(np.linalg.norm(away), 1e-6)
                ang = rng.uniform(-0.6, 0.6)
                c, s = np.cos(ang), np.sin(ang)
                away = np.array([c * away[0] - s * away[1], s * away[0] + c * away[1]])
                self.wp = block + away * rng.uniform(40.0, cfg.near)
            else:
                ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(30.0, cfg.near)
                self.wp = block + dist * np.array([np.cos(ang), np.sin(ang)])
            self.wp = np.clip(self.wp, 30.0, ARENA - 30.0)
            self.timer = int(rng.integers(6, 16))
        self.timer -= 1
        delta = np.clip(self.wp - agent + rng.normal(0.0, cfg.noise, 2), -cfg.max_delta, cfg.max_delta)
        target = np.clip(agent + delta, 0.0, ARENA)
        return target


def generate(cfg: PushTConfig, episodes: int, seed: int = 0) -> Iterator[dict[str, np.ndarray]]:
    """Yield episodes (dicts of per-frame arrays); episode e depends only on (seed, e)."""
    env = make_env(cfg.image_size)
    L = cfg.length
    try:
        for e in range(episodes):
            seq = np.random.SeedSequence([int(seed), e])
            env_seed, = seq.generate_state(1)
            rng = np.random.default_rng(seq.spawn(1)[0])
            obs, info = env.reset(seed=int(env_seed))
            policy = _Policy(cfg, rng)
            frames = np.zeros((L, 3, cfg.image_size, cfg.image_size), np.uint8)
            target, delta = np.zeros((L, 2), np.float32), np.zeros((L, 2), np.float32)
            agent, block = np.zeros((L, 2), np.float32), np.zeros((L, 3), np.float32)
            coverage = np.zeros((L, 1), np.float32)
            for t in range(L):
                frames[t] = obs["pixels"].transpose(2, 0, 1)
                agent[t] = info["pos_agent"]
                pose = info["block_pose"]
                block[t] = (pose[0], pose[1], np.mod(pose[2], 2 * np.pi))
                coverage[t] = info["coverage"] if "coverage" in info else env._get_coverage()
                if t == L - 1:
                    break
                act = policy(np.asarray(info["pos_agent"], float), np.asarray(pose[:2], float))
                target[t], delta[t] = act, act - info["pos_agent"]
                obs, _, _, _, info = env.step(act)  # reaching the goal ends nothing: we keep exploring
            labels = direction_labels(delta)
            labels[-1] = -1
            goal = np.broadcast_to(np.asarray(info["goal_pose"], np.float32), (L, 3)).copy()
            yield {"frames": frames, "actions": target, "actions_delta": delta, "action_labels": labels,
                   "agent": agent, "block": block, "goal": goal, "coverage": coverage}
    finally:
        env.close()
