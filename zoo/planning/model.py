"""A finetuned LAM as an action-conditioned world model, and the visual cost MPPI minimises with it."""
from __future__ import annotations

import torch
import torch.nn.functional as F

from components.lam import LAM
from registry import ConfigError
from zoo.planning.adapter import ActionAdapter

COSTS = ("feature", "state", "pixel")


def pyramid_distance(x: torch.Tensor, goal: torch.Tensor, grid: int, levels: bool = True) -> torch.Tensor:
    """Mean squared distance of patch maps x (...,P,C) to goal (P,C), averaged over a pyramid of average-pooled
    grids (g, g/2, ..., 1). Patch features are local, so at full resolution the distance stops changing once the
    agent no longer overlaps its goal; the coarse levels keep a slope towards it."""
    lead = x.shape[:-2]
    x = x.reshape(-1, grid, grid, x.shape[-1]).permute(0, 3, 1, 2)
    g = goal.reshape(1, grid, grid, -1).permute(0, 3, 1, 2)
    dists = []
    while True:
        dists.append((x - g).pow(2).mean(dim=(1, 2, 3)))
        if not levels or x.shape[-1] == 1:
            break
        x, g = F.avg_pool2d(x, 2, ceil_mode=True), F.avg_pool2d(g, 2, ceil_mode=True)
    return torch.stack(dists).mean(0).reshape(lead)


class LatentWorldModel:
    """Context frames + executed actions + candidate action sequences -> predicted states, and their cost."""

    def __init__(self, lam: LAM, adapter: ActionAdapter, cost: str = "feature", pyramid: bool = True,
                 context: int = 2):
        if cost not in COSTS:
            raise ConfigError(f"eval.planning.cost={cost!r}: use one of {', '.join(COSTS)}")
        if cost == "pixel" and not callable(getattr(lam.decoder, "to_pixels", None)):
            raise ConfigError(f"eval.planning.cost=pixel needs a pixel decoder (decoder.to_pixels); "
                              f"{type(lam.decoder).__name__} decodes to features: use cost=feature")
        self.lam, self.adapter, self.cost_kind, self.pyramid = lam.eval(), adapter.eval(), cost, pyramid
        self.device = next(adapter.parameters()).device
        # The FDM sees the last `context` states (real, then predicted): every step then costs the same, where the
        # full history makes a horizon-H rollout O(H^2) FDM frames (minutes per episode on a CPU).
        self.window = max(1, min(context, lam.dims.frames - 1))
        self.goal = None

    def _frames(self, frames) -> torch.Tensor:
        return torch.as_tensor(frames).to(self.device)[None]  # (1,T,3,H,W) uint8

    @torch.no_grad()
    def set_goal(self, frame) -> None:
        f = self.lam.encode(self._frames(frame[None]))[0, 0]  # (P,D)
        self.goal = {"feature": f, "state": self.lam.states(f[None, None])[0, 0],
                     "pixel": torch.as_tensor(frame, device=self.device).float() / 255}[self.cost_kind]

    @torch.no_grad()
    def predict(self, frames, actions_done: torch.Tensor, actions: torch.Tensor):
        """frames (C,3,H,W) uint8, actions_done (C-1,A) between them, actions (N,H,A) ->
        (states (N,H,P,ds), first-frame features (1,P,D) for the decoder's anchor)."""
        f = self.lam.encode(self._frames(frames))  # (1,C,P,D)
        n = actions.shape[0]
        history = list(self.lam.states(f)[0].unsqueeze(1).expand(-1, n, -1, -1).unbind(0))  # C x (N,P,ds)
        z = self.adapter(torch.cat([actions_done.to(self.device).expand(n, -1, -1), actions.to(self.device)], 1))
        out = []
        for _ in range(actions.shape[1]):
            t = len(history)  # transitions so far: the last one's action is z[:, t-1]
            w = min(t, self.window)
            ds = self.lam.fdm(torch.stack(history[t - w:], 1), z[:, t - w:t])[:, -1]
            history.append(history[-1] + ds)
            out.append(history[-1])
        return torch.stack(out, 1), f[:, 0]

    @torch.no_grad()
    def cost(self, frames, actions_done: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Mean over the horizon of the distance between predicted and goal (features | states | pixels): (N,)."""
        s_hat, anchor = self.predict(frames, actions_done, actions)
        if self.cost_kind == "state":
            pred = s_hat
        else:
            n = s_hat.shape[0]
            pred = self.lam.decoder(s_hat, anchor.expand(n, -1, -1))  # (N,H,P,D)
            if self.cost_kind == "pixel":
                pixels = self.lam.decoder.to_pixels(pred)  # (N,H,3,H,W) in [0,1]
                return (pixels - self.goal).pow(2).mean(dim=(2, 3, 4)).mean(1)
        return pyramid_distance(pred, self.goal, self.lam.dims.grid, self.pyramid).mean(1)
