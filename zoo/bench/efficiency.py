"""`zoo bench efficiency`: paper App. C Tab. 15 on this machine, next to the paper's numbers.

Batch 1, 16-frame clips, forward + backward, FP32 (bf16 autocast and torch.compile are options). Each row is a preset
built at `--scale` with the project's default (offline) encoder. GFLOPs come from PyTorch's FLOP counter with the
corrections in zoo.metrics.efficiency; peak memory is CUDA's peak allocated on a GPU and the allocator's peak of live
tensors on CPU (both what the model holds: weights, gradients, AdamW state, activations). Throughput: all models are
built first, then timed one step each, round after round, so a busy machine slows every row alike; the median per
row is reported, and every speed is also given as a ratio to act_lam.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import torch

from registry import ConfigError, require
from zoo.bench.report import commit, machine, markdown_table
from zoo.metrics.efficiency import Clip, TrainStep, flop_counter

# Paper Tab. 15 (RTX A6000, FP32, batch 1, 16 frames at 256x256): params (M), GFLOPs per frame, peak memory (GiB),
# frames/s. DiLA (123.0M, 169.4, 13.0, 28.6) has a content pathway this project does not build.
PAPER = {
    "plain_lam": (118.4, 162.4, 9.4, 45.8),
    "plain_lam_no_stt": (67.3, 70.1, 5.7, 79.6),
    "mformer": (39.9, 109.3, 5.6, 68.9),
    "aq_idm_only": (44.7, 64.3, 4.0, 118.1),
    "at_fdm_only": (78.7, 50.6, 3.3, 155.9),
    "act_lam": (54.6, 68.2, 3.7, 124.7),
}
ROWS = tuple(PAPER)
# Tab. 15's "AQ-IDM only" / "AT-FDM only" are ACT-LAM with one of its two modules: the same models as Tab. B.1's
# Baseline w/ AQ-IDM / w/ AT-FDM, so they are those presets under the paper's row names.
PRESET_OF = {"aq_idm_only": "baseline_aq", "at_fdm_only": "baseline_at"}


@dataclass
class Row:
    preset: str
    params: int
    gflops_lam: float  # per frame, forward + backward of the LAM on the encoder's features
    gflops_encoder: float  # per frame, the frozen encoder's forward
    peak_mb: float
    step_s: list[float] = field(default_factory=list)  # one timed training step per round
    frames: int = 16

    @property
    def frames_per_s(self) -> float:
        return self.frames / statistics.median(self.step_s) if self.step_s else float("nan")


def dinov2_base_gflops(image_size: int = 224) -> float:
    """GFLOPs per frame of a DINOv2-B forward (the paper's frozen encoder), counted on the meta device: exact for
    the architecture, no weights needed. NaN without `transformers`."""
    try:
        transformers = require("transformers", "dinov2", "the DINOv2 benchmark")
        Dinov2Config, Dinov2Model = transformers.Dinov2Config, transformers.Dinov2Model
    except ImportError:
        return float("nan")
    with torch.device("meta"):
        model = Dinov2Model(Dinov2Config(image_size=image_size))
        x = torch.empty(1, 3, image_size, image_size)
        with torch.no_grad(), flop_counter() as count:
            model(pixel_values=x)
    return count.get_total_flops() / 1e9


def measure(scale: str = "paper", device: str = "cpu", presets=ROWS, rounds: int = 3, warmup: int = 1,
            frames: int = 16, bf16: bool = False, compile: bool = False) -> list[Row]:
    from zoo.config import build_lam, load_config

    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda but no CUDA device is visible: use --device cpu")
    unknown = [p for p in presets if p not in PAPER]
    if unknown:
        raise ConfigError(f"bench efficiency: unknown row(s) {', '.join(unknown)}; rows: {', '.join(ROWS)}")
    rows, steps = [], []
    for preset in presets:
        run = load_config([f"preset={PRESET_OF.get(preset, preset)}", f"scale={scale}", f"dims.frames={frames}"])
        torch.manual_seed(0)
        step = TrainStep(build_lam(run), device=device, autocast=bf16, compile=compile)
        t0 = time.perf_counter()
        enc, lam = step.flops()
        if step.cuda:
            step.sync()
            torch.cuda.reset_peak_memory_stats(step.device)
            step()  # AdamW's state is created on the first step
        peak = step.peak_bytes()  # on CPU this profiles one full step (which also creates AdamW's state)
        n = step.n_frames
        rows.append(Row(preset, step.trainable, lam / n / 1e9, enc / n / 1e9, peak / 2**20, frames=n))
        steps.append(step)
        print(f"[bench] {preset}: {step.trainable / 1e6:.2f}M params, {lam / n / 1e9:.1f} GFLOPs/frame, "
              f"{peak / 2**20:.0f} MiB peak ({time.perf_counter() - t0:.0f}s)")
    for r in range(warmup + rounds):
        # rotate the order each round so no model always runs right after the same neighbour
        for i in range(len(steps)):
            k = (i + r) % len(steps)
            seconds = steps[k].timed()
            if r >= warmup:
                rows[k].step_s.append(seconds)
        if r >= warmup:
            print(f"[bench] round {r - warmup + 1}/{rounds}: " + ", ".join(
                f"{row.preset} {row.step_s[-1]:.2f}s" for row in rows))
    return rows


def _ratio(x: float, ref: float) -> str:
    return f"{x / ref:.2f}" if ref else "-"


def table(rows: list[Row]) -> str:
    """Ours next to the paper, each with its ratio to act_lam (the ratio columns are the comparable ones)."""
    ref = next((r for r in rows if r.preset == "act_lam"), rows[-1])
    pref = PAPER[ref.preset]
    header = ["row", "params M", "paper", "GFLOPs/frame", "paper", "x act_lam", "paper x",
              "peak MiB", "paper GiB", "x act_lam", "paper x", "frames/s", "paper", "x act_lam", "paper x"]
    body = []
    for r in rows:
        p = PAPER[r.preset]
        body.append([r.preset, f"{r.params / 1e6:.3g}", f"{p[0]:.1f}",
                     f"{r.gflops_lam:.3g}", f"{p[1]:.1f}", _ratio(r.gflops_lam, ref.gflops_lam), _ratio(p[1], pref[1]),
                     f"{r.peak_mb:.0f}", f"{p[2]:.1f}", _ratio(r.peak_mb, ref.peak_mb), _ratio(p[2], pref[2]),
                     f"{r.frames_per_s:.2f}", f"{p[3]:.1f}", _ratio(r.frames_per_s, ref.frames_per_s),
                     _ratio(p[3], pref[3])])
    return markdown_table(header, body)


def targets(rows: list[Row], scale: str) -> list[str]:
    """The issue's targets, each with the measured value and whether it is met."""
    by = {r.preset: r for r in rows}
    out = []
    if "plain_lam" in by and "act_lam" in by:
        g = by["plain_lam"].gflops_lam / by["act_lam"].gflops_lam
        out.append(f"GFLOPs plain_lam / act_lam = {g:.2f} (target >= 2.0, paper {162.4 / 68.2:.2f}): "
                   f"{'met' if g >= 2.0 else f'missed by {2.0 - g:.2f}'}")
        t = by["act_lam"].frames_per_s / by["plain_lam"].frames_per_s
        out.append(f"throughput act_lam / plain_lam = {t:.2f} (target >= paper {124.7 / 45.8:.2f}): "
                   f"{'met' if t >= 124.7 / 45.8 else f'missed by {124.7 / 45.8 - t:.2f}'}")
    if scale == "paper":  # absolute numbers only compare at the paper's dimensions
        off = [f"{r.preset} {100 * (r.gflops_lam / PAPER[r.preset][1] - 1):+.0f}%" for r in rows]
        out.append("GFLOPs vs paper (within 15% where the architecture matches): " + ", ".join(off))
    return out


def report(rows: list[Row], scale: str, device: str, rounds: int, bf16: bool, compile: bool) -> str:
    enc = rows[0].gflops_encoder
    dino = dinov2_base_gflops()
    lines = [
        (f"Measured by `zoo bench efficiency --scale {scale} --device {device} --rounds {rounds} "
        f"--threads {torch.get_num_threads()}{' --bf16' if bf16 else ''}{' --compile' if compile else ''}` at commit `{commit()}`."),
        f"Machine: {machine(device)}.",
        "",
        (f"Batch 1, {rows[0].frames}-frame clips, forward + backward, {'bf16 autocast' if bf16 else 'FP32'}. GFLOPs are "
        f"the LAM's (forward + backward per RGB frame); the frozen encoder's forward adds {enc:.2f} GFLOPs/frame here "
        f"(the offline patch encoder), a DINOv2-B forward would add {dino:.1f} to every row. Throughput is the median "
        f"of {rounds} interleaved rounds; paper numbers are an RTX A6000's."),
        "",
        table(rows),
        "",
        *[f"- {t}" for t in targets(rows, scale)],
    ]
    return "\n".join(lines)


def training_profile(scale: str = "cpu", preset: str = "act_lam", steps: int = 5, top: int = 8) -> dict:
    """Training-step throughput at `scale` as `zoo train` runs it (cached features in, the scale's batch size), and
    the ops that cost the most self CPU time over `steps` profiled steps (torch.profiler)."""
    from torch.profiler import ProfilerActivity, profile

    from zoo.config import build_lam, load_config

    run = load_config([f"preset={preset}", f"scale={scale}"])
    d = run.dims
    torch.manual_seed(0)
    step = TrainStep(build_lam(run), Clip(frames=(int(run.train.batch_size), d.frames, d.grid**2, d.feat)), device="cpu")
    step()  # AdamW's state
    seconds = statistics.median(step.timed() for _ in range(steps))
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    events = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in events) or 1
    ops = [(e.key, e.count // steps, e.self_cpu_time_total / total) for e in events[:top]]
    return {"preset": preset, "scale": scale, "batch": int(run.train.batch_size), "frames": step.n_frames,
            "frames_per_s": step.n_frames / seconds, "ops": ops}


def profile_report(p: dict) -> str:
    rows = [[f"`{name}`", str(calls), f"{100 * share:.1f}%"] for name, calls, share in p["ops"]]
    return "\n".join([
        f"Measured by `zoo bench efficiency --profile --scale {p['scale']} --threads {torch.get_num_threads()}` at commit `{commit()}`. Machine: {machine()}.",
        "",
        (f"{p['preset']} at scale={p['scale']}, a training step as `zoo train` runs it (cached features, batch "
         f"{p['batch']} x {p['frames'] // p['batch']} frames, all loss terms, AdamW; no gradient clipping): "
         f"**{p['frames_per_s']:.0f} frames/s**, {torch.get_num_threads()} threads. The ops with the most self CPU "
         "time (torch.profiler, per step):"),
        "",
        markdown_table(["op", "calls/step", "self CPU"], rows),
    ])
