"""AdamW and SGD that are torch's own updates (`torch.optim.adamw.adamw`, `torch.optim.sgd.sgd`) with our bookkeeping.

Why not `torch.optim.AdamW`: every `torch.optim.Optimizer` imports `torch._dynamo` at its first `add_param_group` and
`step`, 1.2-2 s of CPU in each training process (BENCHMARKS.md), longer than a tiny trial trains. The functional
updates import nothing. Each step calls them with the arguments `torch.optim.AdamW.step` passes, so the weights are
bit for bit torch's (tests/test_optim.py), and `state_dict()` has torch's layout, so checkpoints read either way.
"""
from collections.abc import Iterable

import torch
from torch.optim.adamw import adamw
from torch.optim.sgd import sgd


class _Optimizer:
    """One parameter group, its hyperparameters in `param_groups[0]` (a schedule writes `lr` there), and per-parameter
    state: the part of `torch.optim.Optimizer` that training, checkpoints and the efficiency metric use."""

    def __init__(self, params: Iterable[torch.Tensor], **hyper) -> None:
        params = list(params)
        if not params:
            raise ValueError("an optimizer needs at least one parameter")
        self.param_groups = [{"params": params, **hyper}]
        self.state: dict[torch.Tensor, dict[str, torch.Tensor]] = {}

    def zero_grad(self) -> None:
        """Gradients to None, torch's default."""
        for p in self.param_groups[0]["params"]:
            p.grad = None

    def _with_grad(self) -> list[torch.Tensor]:
        return [p for p in self.param_groups[0]["params"] if p.grad is not None]

    def state_dict(self) -> dict:
        """torch's layout: state keyed by the parameter's index, the group's parameters as indices."""
        group = self.param_groups[0]
        index = {id(p): i for i, p in enumerate(group["params"])}
        return {"state": {index[id(p)]: dict(s) for p, s in self.state.items()},
                "param_groups": [{**group, "params": list(range(len(group["params"])))}]}

    def load_state_dict(self, state_dict: dict) -> None:
        """Either layout (this class's or a `torch.optim` optimizer's): hyperparameters as saved, each moment tensor
        on its parameter's device and dtype, `step` as saved (torch keeps it a CPU float32 scalar)."""
        (saved,) = state_dict["param_groups"]
        params = self.param_groups[0]["params"]
        if len(saved["params"]) != len(params):
            raise ValueError(f"the saved optimizer has {len(saved['params'])} parameters, this model trains "
                             f"{len(params)}")
        self.param_groups[0].update({k: v for k, v in saved.items() if k in self.param_groups[0] and k != "params"})
        by_index = dict(zip(saved["params"], params))
        self.state = {by_index[int(i)]: {k: v if k == "step" else v.to(by_index[int(i)]) for k, v in s.items()}
                      for i, s in state_dict["state"].items()}


class AdamW(_Optimizer):
    """`torch.optim.AdamW` (no amsgrad, no maximize), with torch's choice of its foreach kernel."""

    def __init__(self, params: Iterable[torch.Tensor], lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8, weight_decay: float = 1e-2) -> None:
        super().__init__(params, lr=lr, betas=tuple(betas), eps=eps, weight_decay=weight_decay)

    @torch.no_grad()
    def step(self) -> None:
        group, params = self.param_groups[0], self._with_grad()
        for p in params:
            if p not in self.state:  # torch's lazy state: a CPU float32 step counter and two zero moments
                self.state[p] = {"step": torch.tensor(0.0), "exp_avg": torch.zeros_like(p),
                                 "exp_avg_sq": torch.zeros_like(p)}
        states = [self.state[p] for p in params]
        beta1, beta2 = group["betas"]
        adamw(params, [p.grad for p in params], [s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states],
              [], [s["step"] for s in states], amsgrad=False, beta1=beta1, beta2=beta2, lr=group["lr"],
              weight_decay=group["weight_decay"], eps=group["eps"], maximize=False,
              has_complex=any(torch.is_complex(p) for p in params))


class SGD(_Optimizer):
    """`torch.optim.SGD` without momentum or weight decay: the probes' and the planning adapter's plain SGD."""

    def __init__(self, params: Iterable[torch.Tensor], lr: float) -> None:
        super().__init__(params, lr=lr)

    @torch.no_grad()
    def step(self) -> None:
        params = self._with_grad()
        sgd(params, [p.grad for p in params], [], weight_decay=0.0, momentum=0.0,
            lr=self.param_groups[0]["lr"], dampening=0.0, nesterov=False, maximize=False)
