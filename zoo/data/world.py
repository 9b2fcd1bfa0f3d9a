"""The built-in procedural world ("shapes"): an agent pushes a block; optional nuisance the agent cannot control.

Arena: the unit square, x to the right and y down (image rows). The agent is a red disc moved by a 2-D velocity
action a in [-1,1]^2 (displacement a * max_speed per step, clipped at the walls); the block is a blue square pushed
quasi-statically (no momentum: penetration is resolved by moving the block along the contact normal, and the agent
stops where the block meets a wall). In `discrete` action mode the action is one of four unit directions.

Nuisance knobs (all 0 in `clean`): distractor sprites that bounce around on their own, a background texture,
background colour drift, lighting flicker and camera jitter. They draw from their own random stream and never touch
the dynamics, so the same seed gives the same actions and trajectories whatever the knobs say.

Everything is a pure function of (seed, episode index): episode e of seed s is the same whatever the episode count,
and its first L frames are the same whatever the length L.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from zoo.data.errors import DataError

VERSION = 1  # bump when the generated content changes: it keys the on-demand dataset cache
DIRECTIONS = ("right", "up", "left", "down")  # action_labels index this; "up" is -y (towards row 0)
UNIT = np.array([[1.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [0.0, 1.0]])

BACKGROUND = np.array([0.80, 0.78, 0.72], np.float32)
AGENT = np.array([0.86, 0.16, 0.14], np.float32)
BLOCK = np.array([0.14, 0.34, 0.86], np.float32)
_TABLE = 4096  # length of the per-episode flicker / jitter tables (indexed by t mod _TABLE)
_MAX_DISTRACTORS = 8

# The nuisance levels, mild to hard (docs/learning.md measures each one's raw-Δf ceiling and the minimal LAM's probe):
# local nuisances first (sprites, texture, jitter), then the global ones (flicker, colour drift) that change every
# patch at once and, at full strength, erase the action from the features.
VARIANTS: dict[str, dict] = {
    "clean": {"distractors": 0, "texture": 0.0, "color_drift": 0.0, "flicker": 0.0, "jitter": 0.0},
    "mild": {"distractors": 1, "texture": 0.25, "color_drift": 0.0, "flicker": 0.0, "jitter": 0.01},
    "medium": {"distractors": 3, "texture": 0.5, "color_drift": 0.0, "flicker": 0.0, "jitter": 0.02},
    "strong": {"distractors": 3, "texture": 0.5, "color_drift": 0.15, "flicker": 0.05, "jitter": 0.02},
    "nuisance": {"distractors": 3, "texture": 0.5, "color_drift": 0.5, "flicker": 0.15, "jitter": 0.02},  # hard
}


@dataclasses.dataclass
class WorldConfig:
    image_size: int = 64  # square frames, 16..256
    length: int = 32  # frames per episode
    action_mode: str = "continuous"  # continuous | discrete (4 directions)
    max_speed: float = 0.05  # arena units per step at |a| = 1
    agent_radius: float = 0.08  # ~5 px wide at 32x32
    block_half: float = 0.09  # half the block's side
    push_prob: float = 0.6  # chance a new waypoint sends the agent through the block
    # nuisance knobs (0 = off)
    distractors: int = 0  # sprites moving on their own (at most 8)
    texture: float = 0.0  # background texture contrast
    color_drift: float = 0.0  # background colour drift amplitude
    flicker: float = 0.0  # lighting flicker (relative brightness std)
    jitter: float = 0.0  # camera jitter, in arena units (0.02 = ~1.3 px at 64x64)

    def __post_init__(self):
        if not 16 <= self.image_size <= 256:
            raise DataError(f"data.image_size={self.image_size}: the shapes world renders 16..256 px; pick one in range")
        if self.length < 2:
            raise DataError(f"data.length={self.length}: episodes need at least 2 frames")
        if self.action_mode not in ("continuous", "discrete"):
            raise DataError(f"data.action_mode={self.action_mode!r}: use continuous or discrete")
        if not 0 <= self.distractors <= _MAX_DISTRACTORS:
            raise DataError(f"data.knobs.distractors={self.distractors}: use 0..{_MAX_DISTRACTORS}")

    @classmethod
    def from_variant(cls, variant: str = "clean", **overrides) -> WorldConfig:
        if variant not in VARIANTS:
            raise DataError(f"data.variant={variant!r}: unknown variant (available: {', '.join(VARIANTS)})")
        knobs = {**VARIANTS[variant], **{k: v for k, v in overrides.items() if v is not None}}
        return cls(**knobs)


# ---------------------------------------------------------------------------------------------------------- dynamics
def _contact(p: np.ndarray, b: np.ndarray, r: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact of discs p (B,2) radius r with axis-aligned squares b (B,2) half-side h: normal (block->agent), depth."""
    d = p - b
    delta = d - np.clip(d, -h, h)
    dist = np.linalg.norm(delta, axis=-1)
    outside = dist > 1e-9
    normal = np.where(outside[:, None], delta / np.maximum(dist, 1e-9)[:, None], 0.0)
    depth = np.where(outside, np.maximum(r - dist, 0.0), 0.0)
    if not outside.all():  # centre inside the square (only if started overlapping): leave by the shallowest side
        axis = np.argmax(np.abs(d), axis=-1)
        rows = np.arange(len(p))
        sign = np.where(d[rows, axis] >= 0, 1.0, -1.0)
        inner = np.zeros_like(d)
        inner[rows, axis] = sign
        normal = np.where(outside[:, None], normal, inner)
        depth = np.where(outside, depth, r + h - np.abs(d[rows, axis]))
    return normal, depth


def dynamics(cfg: WorldConfig, agent: np.ndarray, block: np.ndarray, action: np.ndarray):
    """One step for a batch: agent (B,2), block (B,2), action (B,2) in [-1,1] -> (agent', block')."""
    r, h = cfg.agent_radius, cfg.block_half
    p = np.clip(agent + np.clip(action, -1.0, 1.0) * cfg.max_speed, r, 1.0 - r)
    normal, depth = _contact(p, block, r, h)
    b = np.clip(block - normal * depth[:, None], h, 1.0 - h)  # pushed, then stopped by the walls
    normal, depth = _contact(p, b, r, h)  # a block stuck at a wall stops the agent
    p = np.clip(p + normal * depth[:, None], r, 1.0 - r)
    return p, b


def direction_labels(actions: np.ndarray) -> np.ndarray:
    """4-way direction bin of each 2-D action (index into DIRECTIONS)."""
    angle = np.arctan2(-actions[..., 1], actions[..., 0])
    return (np.round(angle / (np.pi / 2)).astype(np.int64)) % 4


# ------------------------------------------------------------------------------------------------- episode randomness
def _rngs(seed: int, episode: int):
    """Independent streams: initial state, policy uniforms, policy noise, nuisance."""
    return [np.random.default_rng([int(seed), int(episode), k]) for k in range(4)]


def initial_state(cfg: WorldConfig, seed: int, episode: int) -> dict:
    rng = _rngs(seed, episode)[0]
    r, h = cfg.agent_radius, cfg.block_half
    # The agent starts 0.2..0.5 from the block, so short episodes still reach it.
    block = rng.uniform(0.2, 0.8, size=(32, 2))
    angle, dist = rng.uniform(0, 2 * np.pi, size=32), rng.uniform(0.2, 0.5, size=32)
    agent = block + dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    ok = np.flatnonzero(np.all((agent > 0.12) & (agent < 0.88), axis=1)
                        & (np.abs(agent - block).max(axis=1) > r + h + 0.03))
    i = ok[0] if ok.size else 0  # 32 draws all rejected is vanishingly rare
    agent, block = agent[i], block[i]
    goal = rng.uniform(0.2, 0.8, size=4)  # [agent_x, agent_y, block_x, block_y] target for planning
    return {"agent": agent, "block": block, "goal": goal, "t": 0}


def nuisance_params(seed: int, episode: int) -> dict:
    """Per-episode nuisance draws, independent of the knob values (knobs only scale them)."""
    rng = _rngs(seed, episode)[3]
    k = _MAX_DISTRACTORS
    speed = rng.uniform(0.015, 0.04, size=k)
    angle = rng.uniform(0, 2 * np.pi, size=k)
    return {
        "d_pos": rng.uniform(0.1, 0.9, size=(k, 2)),
        "d_vel": np.stack([np.cos(angle), np.sin(angle)], -1) * speed[:, None],
        "d_size": rng.uniform(0.04, 0.07, size=k),
        "d_color": rng.uniform(0.1, 0.95, size=(k, 3)).astype(np.float32),
        "d_square": rng.random(k) < 0.5,
        "tex_freq": rng.uniform(2.0, 7.0, size=3) * np.exp(1j * rng.uniform(0, 2 * np.pi, size=3)),
        "tex_phase": rng.uniform(0, 2 * np.pi, size=3),
        "tex_color": rng.uniform(-1.0, 1.0, size=3).astype(np.float32),
        "drift_period": rng.uniform(20.0, 60.0, size=3),
        "drift_phase": rng.uniform(0, 2 * np.pi, size=3),
        "flicker": np.clip(rng.standard_normal(_TABLE), -2.5, 2.5).astype(np.float32),
        "jitter": rng.uniform(-1.0, 1.0, size=(_TABLE, 2)),
    }


# --------------------------------------------------------------------------------------------------------- rendering
def _bounce(p0: np.ndarray, v: np.ndarray, t: np.ndarray, margin: np.ndarray) -> np.ndarray:
    """Closed-form position of a sprite bouncing between the walls: p0 + v t reflected into [m, 1-m]."""
    span = 1.0 - 2.0 * margin
    u = np.mod(p0 + v * t - margin, 2.0 * span)
    return margin + np.where(u > span, 2.0 * span - u, u)


def render(cfg: WorldConfig, agent: np.ndarray, block: np.ndarray, t: np.ndarray,
           nuisance: list[dict] | dict, episode_of: np.ndarray | None = None) -> np.ndarray:
    """Frames (F,3,H,W) uint8 for states agent (F,2), block (F,2) at steps t (F,).

    `nuisance` is one episode's params, or a list of them with `episode_of` (F,) picking each frame's episode.
    Vectorised over frames and pixels; objects have a one-pixel soft edge so sub-pixel motion shows.
    """
    F = len(agent)
    t = np.asarray(t)
    if isinstance(nuisance, dict):
        nuisance, episode_of = [nuisance], np.zeros(F, np.int64)
    gather = lambda key: np.stack([n[key] for n in nuisance])[episode_of]
    shift = np.zeros((F, 2), np.float32)  # camera offset in arena units
    if cfg.jitter:
        table = np.stack([n["jitter"] for n in nuisance])  # (E,_TABLE,2)
        shift = (table[episode_of, t % _TABLE] * cfg.jitter).astype(np.float32)
    img = _background(cfg, t, shift, gather)
    if cfg.distractors:
        pos, vel, size = gather("d_pos"), gather("d_vel"), gather("d_size")
        color, is_sq = gather("d_color"), gather("d_square")
        for k in range(cfg.distractors):
            c = _bounce(pos[:, k], vel[:, k], t[:, None], size[:, k, None]).astype(np.float32)
            _sprite(img, shift, c, size[:, k].astype(np.float32), 0.07, is_sq[:, k], color[:, k])
    ones = np.ones(F, np.float32)
    _sprite(img, shift, block.astype(np.float32), ones * cfg.block_half, cfg.block_half, True, BLOCK)
    _sprite(img, shift, agent.astype(np.float32), ones * cfg.agent_radius, cfg.agent_radius, False, AGENT)
    if cfg.flicker:
        gain = 1.0 + cfg.flicker * np.stack([n["flicker"] for n in nuisance])[episode_of, t % _TABLE]
        img *= gain[:, None, None, None]
    img *= 255.0  # in place: at 64x64 these full-frame passes are most of the rendering time
    img += 0.5
    np.clip(img, 0, 255, out=img)
    return np.ascontiguousarray(img.astype(np.uint8).transpose(0, 3, 1, 2))


def _background(cfg: WorldConfig, t: np.ndarray, shift: np.ndarray, gather) -> np.ndarray:
    """(F,S,S,3) float frames of the arena before any sprite: its colour (drifting) and texture (moving with the
    camera)."""
    F, S = len(shift), cfg.image_size
    img = np.empty((F, S, S, 3), np.float32)
    base = np.broadcast_to(BACKGROUND, (F, 3)).copy()
    if cfg.color_drift:
        period, phase = gather("drift_period"), gather("drift_phase")
        base += 0.2 * cfg.color_drift * np.sin(2 * np.pi * t[:, None] / period + phase).astype(np.float32)
    img[:] = base[:, None, None, :]
    if cfg.texture:
        centre = ((np.arange(S) + 0.5) / S).astype(np.float32)
        X = centre[None, None, :] - shift[:, 0, None, None]  # (F,1,S) arena x of each pixel column
        Y = centre[None, :, None] - shift[:, 1, None, None]  # (F,S,1)
        freq, phase, color = gather("tex_freq"), gather("tex_phase"), gather("tex_color")
        tex = np.zeros((F, S, S), np.float32)
        for k in range(freq.shape[1]):
            fx = freq[:, k].real.astype(np.float32)[:, None, None]
            fy = freq[:, k].imag.astype(np.float32)[:, None, None]
            tex += np.cos(2 * np.pi * (fx * X + fy * Y) + phase[:, k, None, None].astype(np.float32))
        img += (0.3 * cfg.texture / 3.0) * tex[..., None] * (1.0 + color[:, None, None, :])
    return img


def _sprite(img: np.ndarray, shift: np.ndarray, c: np.ndarray, size: np.ndarray, extent: float, is_square,
            color) -> None:
    """Composite one sprite per frame into `img` (F,S,S,3) (centres c (F,2), sizes (F,)) inside a small window
    around it; `is_square` True, False, or per frame (F,)."""
    F, S = img.shape[:2]
    px = np.float32(1.0 / S)
    w = min(S, int(np.ceil(2 * extent * S)) + 3)
    corner = np.floor((c + shift) * S - 0.5 - (w - 1) / 2 + 0.5).astype(np.int64)
    corner = np.clip(corner, 0, S - w)
    cols = corner[:, 0, None] + np.arange(w)  # (F,w)
    rows = corner[:, 1, None] + np.arange(w)
    dx = (cols + 0.5) * px - shift[:, 0, None] - c[:, 0, None]  # arena offsets from the centre
    dy = (rows + 0.5) * px - shift[:, 1, None] - c[:, 1, None]
    dx, dy, size = dx[:, None, :].astype(np.float32), dy[:, :, None].astype(np.float32), size[:, None, None]
    alpha_sq = None
    if is_square is not False:
        alpha_sq = (np.clip((size - np.abs(dx)) / px + 0.5, 0, 1) * np.clip((size - np.abs(dy)) / px + 0.5, 0, 1))
    alpha = alpha_sq
    if is_square is not True:
        alpha_disc = np.clip((size - np.sqrt(dx * dx + dy * dy)) / px + 0.5, 0, 1)
        alpha = alpha_disc if alpha_sq is None else np.where(is_square[:, None, None], alpha_sq, alpha_disc)
    frame_i = np.arange(F)[:, None, None]
    ri, ci = rows[:, :, None], cols[:, None, :]
    patch = img[frame_i, ri, ci]  # (F,w,w,3)
    patch += alpha[..., None] * (np.broadcast_to(color, (F, 3))[:, None, None, :] - patch)
    img[frame_i, ri, ci] = patch


# ------------------------------------------------------------------------------------------------ exploratory policy
class ExplorationPolicy:
    """Random waypoints, half of them through the block; smoothly varying velocities (or held 4-way moves).

    Vectorised over a batch of episodes; its randomness is drawn per episode up front, so episode e is identical
    whichever batch it is generated in.
    """

    def __init__(self, cfg: WorldConfig, seed: int, episodes: list[int], agent: np.ndarray):
        self.cfg = cfg
        L = cfg.length
        streams = [_rngs(seed, e) for e in episodes]
        self.u = np.stack([s[1].random((L, 8)) for s in streams])  # (B,L,8)
        self.n = np.stack([s[2].standard_normal((L, 2)) for s in streams])  # (B,L,2)
        B = len(episodes)
        self.wp = agent.copy()
        self.timer = np.zeros(B, np.int64)
        self.speed = np.ones(B)
        self.prev = np.zeros((B, 2))
        self.hold = np.zeros(B, np.int64)
        self.dir = np.zeros(B, np.int64)
        self.last_agent = agent.copy()
        self.prev_cmd = np.zeros((B, 2))

    def __call__(self, t: int, agent: np.ndarray, block: np.ndarray) -> np.ndarray:
        cfg, u = self.cfg, self.u[:, t]
        # Blocked last step (pressing a block that sits at a wall)? Then give up that waypoint.
        moved = np.linalg.norm(agent - self.last_agent, axis=-1)
        blocked = moved < 0.5 * np.linalg.norm(self.prev_cmd, axis=-1) * cfg.max_speed
        self.last_agent = agent.copy()
        need = (self.timer <= 0) | (np.linalg.norm(self.wp - agent, axis=-1) < 0.04) | blocked
        through = block - agent
        through /= np.maximum(np.linalg.norm(through, axis=-1, keepdims=True), 1e-6)
        rot = (u[:, 1] - 0.5) * 0.8
        c, s = np.cos(rot), np.sin(rot)
        through = np.stack([c * through[:, 0] - s * through[:, 1], s * through[:, 0] + c * through[:, 1]], -1)
        # Push only where the block would stay off the walls: a block at a wall cannot be pulled back.
        landing = block + (0.22 + cfg.agent_radius + cfg.block_half) * through
        room = np.all((landing > cfg.block_half) & (landing < 1.0 - cfg.block_half), axis=-1)
        push = (u[:, 0] < cfg.push_prob) & room & ~blocked
        new_wp = np.where(push[:, None], block + 0.22 * through, 0.1 + 0.8 * u[:, 2:4])
        self.wp = np.where(need[:, None], np.clip(new_wp, 0.12, 0.88), self.wp)
        self.timer = np.where(need, 6 + (u[:, 4] * 14).astype(np.int64), self.timer - 1)
        self.speed = np.where(need, 0.4 + 0.6 * u[:, 5], self.speed)
        vec = self.wp - agent
        dist = np.maximum(np.linalg.norm(vec, axis=-1, keepdims=True), 1e-6)
        desired = vec / dist * np.minimum(self.speed[:, None], dist / cfg.max_speed)
        if cfg.action_mode == "discrete":
            pick = (self.hold <= 0) | need
            self.dir = np.where(pick, np.argmax(desired @ UNIT.T, axis=-1), self.dir)
            self.hold = np.where(pick, 1 + (u[:, 6] * 4).astype(np.int64), self.hold) - 1
            action = UNIT[self.dir].copy()
        else:
            action = np.clip(0.5 * self.prev + 0.5 * desired + 0.15 * self.n[:, t], -1.0, 1.0)
            self.prev = action
        # what the agent can actually do from here (walls) is what "blocked" is judged against
        r = cfg.agent_radius
        self.prev_cmd = (np.clip(agent + action * cfg.max_speed, r, 1.0 - r) - agent) / cfg.max_speed
        return action


# -------------------------------------------------------------------------------------------------------- generation
def generate(cfg: WorldConfig, episodes: int, seed: int = 0, batch: int = 64) -> Iterator[dict[str, np.ndarray]]:
    """Yield episodes as dicts of per-frame arrays (see store.py for the per-frame convention)."""
    L = cfg.length
    group = max(1, (1 << 21) // (cfg.image_size ** 2))  # frames rendered per call: ~2M pixels keeps arrays cached
    for start in range(0, episodes, batch):
        ids = list(range(start, min(start + batch, episodes)))
        B = len(ids)
        init = [initial_state(cfg, seed, e) for e in ids]
        agent = np.stack([s["agent"] for s in init])
        block = np.stack([s["block"] for s in init])
        policy = ExplorationPolicy(cfg, seed, ids, agent)
        agents, blocks, actions = np.zeros((B, L, 2)), np.zeros((B, L, 2)), np.zeros((B, L, 2))
        for t in range(L):
            agents[:, t], blocks[:, t] = agent, block
            if t == L - 1:
                break  # the last frame takes no action
            act = policy(t, agent, block)
            actions[:, t] = act
            agent, block = dynamics(cfg, agent, block, act)
        nuis = [nuisance_params(seed, e) for e in ids]
        episode_of = np.repeat(np.arange(B), L)
        steps = np.tile(np.arange(L), B)
        flat_a, flat_b = agents.reshape(-1, 2), blocks.reshape(-1, 2)
        frames = np.concatenate([render(cfg, flat_a[i:i + group], flat_b[i:i + group], steps[i:i + group], nuis,
                                        episode_of[i:i + group]) for i in range(0, B * L, group)])
        frames = frames.reshape(B, L, 3, cfg.image_size, cfg.image_size)
        labels = direction_labels(actions)
        labels[:, -1] = -1
        for j in range(B):
            yield {
                "frames": frames[j],
                "actions": actions[j].astype(np.float32),
                "action_labels": labels[j],
                "agent": agents[j].astype(np.float32),
                "block": blocks[j].astype(np.float32),
                "goal": np.broadcast_to(init[j]["goal"].astype(np.float32), (L, 4)).copy(),
            }


ACTION_SPACES = {"velocity": {"field": "actions", "low": [-1.0, -1.0], "high": [1.0, 1.0], "names": ["vx", "vy"]}}


# --------------------------------------------------------------------------------------------------------- simulator
class World:
    """Step-by-step simulator with the dataset's dynamics and rendering, for planning and interactive checks.

        world = World(WorldConfig.from_variant("nuisance"))
        frame = world.reset(seed=0, episode=3)   # (3,H,W) uint8, the same start as episode 3 of dataset seed 0
        frame = world.step([0.5, -1.0])
        s = world.get_state(); ...; world.set_state(s)
    """

    def __init__(self, cfg: WorldConfig | None = None):
        self.cfg = cfg or WorldConfig()
        self.reset()

    def reset(self, seed: int = 0, episode: int = 0) -> np.ndarray:
        self.seed, self.episode = int(seed), int(episode)
        s = initial_state(self.cfg, seed, episode)
        self.agent, self.block, self.goal, self.t = s["agent"], s["block"], s["goal"], 0
        self._nuisance = nuisance_params(seed, episode)
        return self.render()

    def step(self, action) -> np.ndarray:
        action = np.asarray(action, np.float64).reshape(1, 2)
        agent, block = dynamics(self.cfg, self.agent[None], self.block[None], action)
        self.agent, self.block, self.t = agent[0], block[0], self.t + 1
        return self.render()

    def render(self) -> np.ndarray:
        return render(self.cfg, self.agent[None], self.block[None], np.array([self.t]), self._nuisance)[0]

    def get_state(self) -> dict:
        return {"agent": self.agent.copy(), "block": self.block.copy(), "goal": self.goal.copy(), "t": self.t,
                "seed": self.seed, "episode": self.episode}

    def set_state(self, state: dict) -> None:
        if (state.get("seed", self.seed), state.get("episode", self.episode)) != (self.seed, self.episode):
            self.seed, self.episode = int(state["seed"]), int(state["episode"])
            self._nuisance = nuisance_params(self.seed, self.episode)
        self.agent = np.asarray(state["agent"], np.float64).copy()
        self.block = np.asarray(state["block"], np.float64).copy()
        self.goal = np.asarray(state.get("goal", self.goal), np.float64).copy()
        self.t = int(state.get("t", self.t))

    def success(self, tol: float = 0.05) -> bool:
        """The block is within `tol` of its goal position."""
        return bool(np.linalg.norm(self.block - self.goal[2:4]) < tol)
