"""`zoo bench flops`: how close a training step is to this machine's own matmul limit, at the same thread count.

Achieved FLOP/s = the step's FLOPs (PyTorch's FLOP counter: matmuls, convolutions, attention; elementwise ops and
the optimizer count zero) / its median time. The limit is a large square FP32 matmul timed the same way in the same
run. Two steps, as the sweeps run them at scale=cpu on cached features: the pretrain stage's (act_lam, every part
trained, the paper's losses) and an FDM trial's (the utilization protocol: adapter, IDM and decoder frozen, L_grid
only). Then, per op, the share of the step's time against its share of the FLOPs: an op with time and no FLOPs is
where the step waits on memory or on Python.
"""
from __future__ import annotations

import statistics
import time

import torch

from zoo.bench.report import commit, machine, markdown_table
from zoo.metrics.efficiency import Clip, TrainStep, flop_counter

STEPS = {"pretrain": ("act_lam", "paper", []), "fdm trial": ("act_lam", "state", ["adapter", "idm", "decoder"])}


def matmul_flops(n: int = 1024, rounds: int = 5) -> float:
    """FLOP/s of an n x n FP32 matmul on the CPU at torch's current thread count (the median of `rounds`)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - start)
    return 2 * n**3 / statistics.median(times)


def train_step(name: str, scale: str) -> TrainStep:
    from zoo.config import build_lam, load_config

    preset, loss, frozen = STEPS[name]
    run = load_config([f"preset={preset}", f"scale={scale}", f"loss={loss}"])
    torch.manual_seed(0)
    lam = build_lam(run)
    lam.freeze(frozen)
    d = run.dims
    return TrainStep(lam, Clip(frames=(int(run.train.batch_size), d.frames, d.grid**2, d.feat)), device="cpu",
                     loss_cfg=run.loss, lr=run.train.lr)


def measure(scale: str = "cpu", rounds: int = 5, top: int = 6) -> dict:
    from torch.profiler import ProfilerActivity, profile

    out = {"threads": torch.get_num_threads(), "scale": scale, "rounds": rounds, "steps": {}}
    peak = []
    for name in STEPS:
        step = train_step(name, scale)
        step()  # AdamW's state, first-call allocations
        with flop_counter() as counter:
            step.forward_backward(step.encode())
        flops = counter.get_total_flops()
        by_op = {str(op): n for op, n in counter.get_flop_counts().get("Global", {}).items()}
        peak.append(matmul_flops())
        seconds = statistics.median(step.timed() for _ in range(rounds))
        peak.append(matmul_flops())
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(rounds):
                step()
        events = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
        total = sum(e.self_cpu_time_total for e in events) or 1
        ops = [(e.key, e.self_cpu_time_total / total, _op_flops(e.key, by_op) / max(flops, 1)) for e in events[:top]]
        out["steps"][name] = {"flops": flops, "seconds": seconds, "ops": ops}
    out["peak"] = statistics.median(peak)
    return out


def _op_flops(key: str, by_op: dict[str, int]) -> float:
    """The FLOPs the counter gave to a profiler op (`aten::mm` <- `aten.mm.default`, summed over overloads)."""
    name = key.removeprefix("aten::")
    return sum(n for op, n in by_op.items() if op.split(".")[1:2] == [name] or op == name)


def report(m: dict) -> str:
    peak = m["peak"]
    rows = [[name, f"{s['flops'] / 1e9:.2f}", f"{1000 * s['seconds']:.0f}", f"{s['flops'] / s['seconds'] / 1e9:.1f}",
             f"{100 * s['flops'] / s['seconds'] / peak:.0f}%"] for name, s in m["steps"].items()]
    lines = [
        (f"Measured by `zoo bench flops --scale {m['scale']} --rounds {m['rounds']} --threads {m['threads']}` at "
        f"commit `{commit()}`. Machine: {machine()}."),
        "",
        (f"The limit: a 1024 x 1024 FP32 matmul at {m['threads']} thread(s), **{peak / 1e9:.1f} GFLOP/s** (the median "
         "of timings taken between the steps'). A step's FLOPs are PyTorch's count of its forward and backward "
         f"(matmuls, convolutions, attention); its time is the median of {m['rounds']} full steps (AdamW included)."),
        "",
        markdown_table(["step", "GFLOPs/step", "ms/step", "achieved GFLOP/s", "of the matmul limit"], rows),
    ]
    for name, s in m["steps"].items():
        ops = [[f"`{key}`", f"{100 * t:.1f}%", f"{100 * f:.1f}%"] for key, t, f in s["ops"]]
        lines += ["", f"{name} step: the ops with the most self CPU time, against their share of its FLOPs:", "",
                  markdown_table(["op", "time", "FLOPs"], ops)]
    return "\n".join(lines)
