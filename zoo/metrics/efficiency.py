"""Training-time efficiency (paper App. C; docs/design.md section 4 `eff/*`): batch 1, 16-frame clips, FP32.

What is measured, on a deep copy of the LAM (the caller's model and its gradients are untouched):

- `eff/params_trainable`, `eff/params_frozen`: parameters with and without requires_grad, over the whole LAM
  including the encoder (a frozen DINOv2 counts as frozen; the patch encoder has no parameters).
- `eff/gflops_per_frame`: FLOPs of one training step divided by the number of RGB frames in the clip (B*T), where
  one step is the encoder forward on uint8 frames (no grad) + the LAM's teacher-forced forward on those features
  + `lam_loss(out, LossConfig())` + its backward. No optimizer update. Counted with PyTorch's
  `torch.utils.flop_counter.FlopCounterMode`, which counts matmuls, convolutions and attention kernels only
  (2 FLOPs per multiply-add; bias adds, norms, activations, softmax and the loss's elementwise ops are not
  counted). Two gaps of that counter in torch 2.13 are corrected here (see `FLOP_CORRECTIONS`):
    * CPU's fused attention kernel (`_scaled_dot_product_flash_attention_for_cpu` and its backward) has no formula
      and would count 0; it gets the same formula as the CUDA attention kernels (full, non-causal score matrix).
    * `convolution_backward` ignores `groups` for the weight gradient, over-counting a depthwise conv's by a
      factor of `groups` (x384 for AQ-IDM's paper-scale transition blocks); it is counted as one forward's worth
      for each of the input and weight gradients, which is exact.
  `eff/gflops_per_frame_encoder` and `eff/gflops_per_frame_lam` split the total.
- `eff/peak_mem_mb`: peak bytes of tensors held by the training setup (weights, buffers, gradients, AdamW state,
  activations, inputs) during a training step, in MiB. On CUDA: `torch.cuda.max_memory_allocated` over the warmup
  and timed steps, minus what was allocated before the model copy (so the caller's own tensors do not count). On
  CPU there is no allocator peak counter: the tensors alive before the step (weights, buffers, optimizer state,
  inputs) are summed, and the peak of live CPU allocations during one step is read from PyTorch's profiler with
  `profile_memory=True` (the allocator's own alloc/free events, not RSS, so malloc caching does not distort it).
  NaN if the profiler's events cannot be read.
- `eff/frames_per_s`: B*T / mean wall time of a full training step (the step above plus an AdamW update), over
  `steps` timed steps after `warmup` untimed ones, synchronised on CUDA.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode

from registry import METRICS
from zoo.metrics.common import model_device
from zoo.metrics.family import EvalInputs, FamilyResult
from zoo.optim import AdamW

aten = torch.ops.aten


def _attention_flops(q, k, v) -> tuple[int, int, int, int, int]:
    """(batch*heads, sq, sk, dq, dv) of SDPA's (...,S,d) query, key and value shapes."""
    batch = math.prod(q[:-2])
    return batch, q[-2], k[-2], q[-1], v[-1]


def _sdpa_forward_flop(query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    """QK^T and AV: 2*b*sq*sk*(dq + dv), as torch's formula for the CUDA kernels."""
    b, sq, sk, dq, dv = _attention_flops(query_shape, key_shape, value_shape)
    return 2 * b * sq * sk * (dq + dv)


def _sdpa_backward_flop(grad_out_shape, query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    """Recomputed scores, dV, dP, dQ, dK: 2*b*sq*sk*(3*dq + 2*dv), as torch's formula for the CUDA kernels."""
    b, sq, sk, dq, dv = _attention_flops(query_shape, key_shape, value_shape)
    return 2 * b * sq * sk * (3 * dq + 2 * dv)


def _conv_backward_flop(grad_out_shape, x_shape, w_shape, *args, out_shape=None, **kwargs) -> int:
    """Each requested gradient (input, weight) costs exactly one forward convolution's multiply-adds. `args`:
    aten.convolution_backward's bias sizes, stride, padding, dilation, transposed, output padding, groups and
    output mask, in its order.

    Forward: 2 * (output elements) * (C_in/groups * kernel) for a conv; for a transposed conv the roles of input
    and output swap, 2 * (input elements) * (C_out/groups * kernel). Both are 2 * numel * prod(w_shape[1:]).
    """
    transposed, output_mask = args[4], args[7]
    forward = 2 * math.prod(x_shape if transposed else grad_out_shape) * math.prod(w_shape[1:])
    return forward * (int(bool(output_mask[0])) + int(bool(output_mask[1])))


FLOP_CORRECTIONS = {aten.convolution_backward: _conv_backward_flop}
if hasattr(aten, "_scaled_dot_product_flash_attention_for_cpu"):
    FLOP_CORRECTIONS[aten._scaled_dot_product_flash_attention_for_cpu] = _sdpa_forward_flop
if hasattr(aten, "_scaled_dot_product_flash_attention_for_cpu_backward"):
    FLOP_CORRECTIONS[aten._scaled_dot_product_flash_attention_for_cpu_backward] = _sdpa_backward_flop


def flop_counter(corrected: bool = True) -> FlopCounterMode:
    """PyTorch's FLOP counter, silent, with `FLOP_CORRECTIONS` unless corrected=False."""
    return FlopCounterMode(display=False, custom_mapping=dict(FLOP_CORRECTIONS) if corrected else None)


def _tensor_bytes(tensors) -> int:
    seen, total = set(), 0
    for t in tensors:
        if torch.is_tensor(t) and t.data_ptr() not in seen:
            seen.add(t.data_ptr())
            total += t.untyped_storage().nbytes()
    return total


def _optimizer_tensors(opt):
    for state in opt.state.values():
        yield from (v for v in state.values() if torch.is_tensor(v))


def _cpu_step_peak_bytes(fn) -> float:
    """Peak of live CPU tensor bytes allocated during fn(), relative to its start, from the profiler's events."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        fn()
    try:
        events = [e for e in prof.profiler.kineto_results.events() if e.name() == "[memory]"]
        cpu = torch.autograd.DeviceType.CPU
        live = peak = 0
        for e in sorted(events, key=lambda e: e.start_ns()):
            if e.device_type() == cpu:
                live += e.nbytes()
                peak = max(peak, live)
        return float(peak)
    except (AttributeError, RuntimeError):  # a torch whose profiler exposes its events differently
        return float("nan")


@dataclasses.dataclass(frozen=True)
class Clip:
    """What a measured step trains on. frames: None (random uint8 clips of `batch_size` x `clip_len` (default the
    model's dims.frames) frames at the encoder's `image_size`), a uint8 tensor (B,T,3,H,W), a frames shape
    (B,T,3,H,W), or a feature shape (B,T,P,D) to skip the encoder."""

    frames: Any = None
    clip_len: int | None = None
    image_size: int | None = None
    batch_size: int = 1


def _clip_inputs(lam, clip: Clip, device):
    """uint8 frames (B,T,3,H,W) to encode, or float features (B,T,P,D) when a 4-dim feature shape is given."""
    frames, clip_len, image_size, batch_size = clip.frames, clip.clip_len, clip.image_size, clip.batch_size
    gen = torch.Generator().manual_seed(0)
    if torch.is_tensor(frames):
        if frames.dim() != 5:
            raise ValueError(f"efficiency: frames must be (B,T,3,H,W), got {tuple(frames.shape)}")
        return frames.to(device), True
    if frames is not None:
        shape = tuple(int(x) for x in frames)
        if len(shape) == 4:  # a feature shape: the encoder is not run or counted
            return torch.randn(shape, generator=gen).to(device), False
        if len(shape) != 5:
            raise ValueError(f"efficiency: a shape must be frames (B,T,3,H,W) or features (B,T,P,D), got {shape}")
    else:
        size = image_size or getattr(lam.encoder, "image_size", None)
        if size is None:
            raise ValueError("efficiency: the encoder does not say its image size; pass image_size= or frames=")
        shape = (batch_size, clip_len or lam.dims.frames, 3, size, size)
    return torch.randint(0, 256, shape, generator=gen, dtype=torch.uint8).to(device), True


class TrainStep:
    """One training step of a deep copy of `lam` (the caller's model and its gradients are untouched), split so that
    FLOPs, timing and memory can be measured separately and several models can be timed interleaved.

    autocast: bf16 autocast on CUDA (paper numbers are FP32; off by default). compile: torch.compile the LAM copy.
    """

    def __init__(self, lam, clip: Clip = Clip(), device=None, *, loss_cfg=None, lr: float = 1e-4, autocast: bool = False,
                 compile: bool = False):
        from components.losses import LossConfig

        self.device = torch.device(device) if device is not None else model_device(lam)
        self.cuda = self.device.type == "cuda"
        self.loss_cfg = loss_cfg or LossConfig()
        self.trainable = sum(p.numel() for p in lam.parameters() if p.requires_grad)
        self.frozen = sum(p.numel() for p in lam.parameters() if not p.requires_grad)
        self.base = torch.cuda.memory_allocated(self.device) if self.cuda else 0
        self.model = copy.deepcopy(lam).to(self.device)
        self.model.train()
        self.model.encoder.eval()  # frozen: the training loop keeps it in eval mode
        self.forward = torch.compile(self.model) if compile else self.model
        self.autocast = torch.autocast("cuda", dtype=torch.bfloat16, enabled=autocast and self.cuda)
        self.x, self.is_frames = _clip_inputs(self.model, clip, self.device)
        self.n_frames = self.x.shape[0] * self.x.shape[1]
        self.params = [p for p in self.model.parameters() if p.requires_grad]
        for p in self.params:
            p.grad = None
        self.opt = AdamW(self.params, lr=lr) if self.params else None

    def encode(self):
        return self.model.encode(self.x) if self.is_frames else self.x

    def forward_backward(self, f) -> None:
        from components.losses import lam_loss

        c = self.loss_cfg  # as the training loop: no extra IDM pass or decoder for a loss term weighted 0
        with self.autocast:
            out = self.forward(f, consistency=c.lambda_a > 0, symmetry=c.lambda_s > 0, reconstruct=c.lambda_r > 0,
                               rollout=c.lambda_rollout > 0)
            loss, _ = lam_loss(out, c)
        if loss.requires_grad:
            loss.backward()

    def __call__(self) -> None:
        """A full training step: encoder, LAM forward + loss + backward, AdamW update."""
        self.forward_backward(self.encode())
        if self.opt is not None:
            self.opt.step()
            self.opt.zero_grad()

    def sync(self) -> None:
        if self.cuda:
            torch.cuda.synchronize(self.device)

    def flops(self, corrected: bool = True) -> tuple[int, int]:
        """(encoder, LAM) FLOPs of one step without the optimizer update; counted on the eager model."""
        with flop_counter(corrected) as enc_count:
            f = self.encode()
        forward, self.forward = self.forward, self.model  # the counter needs eager ops
        try:
            with flop_counter(corrected) as lam_count:
                self.forward_backward(f)
        finally:
            self.forward = forward
        for p in self.params:
            p.grad = None
        return enc_count.get_total_flops(), lam_count.get_total_flops()

    def timed(self) -> float:
        """Wall seconds of one synchronised training step."""
        self.sync()
        start = time.perf_counter()
        self()
        self.sync()
        return time.perf_counter() - start

    def peak_bytes(self) -> float:
        """Peak bytes held during a step (see the module docstring): CUDA's allocator peak since the model copy, or
        on CPU the static tensors plus the profiler's peak of live allocations during one step."""
        if self.cuda:
            return float(torch.cuda.max_memory_allocated(self.device) - self.base)
        static = _tensor_bytes([*self.model.parameters(), *self.model.buffers(), self.x,
                                *(_optimizer_tensors(self.opt) if self.opt is not None else ())])
        return static + _cpu_step_peak_bytes(self)


def efficiency(lam, clip: Clip = Clip(), device=None, *, warmup: int = 2, steps: int = 5, loss_cfg=None,
               lr: float = 1e-4, corrected_flops: bool = True) -> dict[str, float]:
    """The `eff/*` keys (see the module docstring for exactly what each counts) of a training step on `clip` (with a
    feature shape, `eff/gflops_per_frame_encoder` is 0 and frames count as T per clip). device: default the LAM's.
    """
    step = TrainStep(lam, clip, device, loss_cfg=loss_cfg, lr=lr)
    enc_flops, lam_flops = step.flops(corrected_flops)
    if step.cuda:
        step.sync()
        torch.cuda.reset_peak_memory_stats(step.device)
    for _ in range(max(1, warmup)):  # at least one: AdamW creates its state on the first step
        step()
    elapsed = sum(step.timed() for _ in range(max(1, steps))) / max(1, steps)
    n = step.n_frames
    return {
        "eff/params_trainable": float(step.trainable),
        "eff/params_frozen": float(step.frozen),
        "eff/gflops_per_frame": (enc_flops + lam_flops) / n / 1e9,
        "eff/gflops_per_frame_encoder": enc_flops / n / 1e9,
        "eff/gflops_per_frame_lam": lam_flops / n / 1e9,
        "eff/peak_mem_mb": step.peak_bytes() / 2**20,
        "eff/frames_per_s": n / elapsed,
    }


@dataclasses.dataclass
class EffConfig:
    warmup: int = 2  # untimed steps
    steps: int = 5  # timed steps
    batch_size: int = 1  # the paper's

    def __post_init__(self):
        if self.steps < 1 or self.warmup < 0 or self.batch_size < 1:
            raise ValueError("eval.eff: steps and batch_size must be >= 1, warmup >= 0")


# params and FLOPs are counted, and peak memory is the same allocations each time: equal on every seed; frames/s
# is timed and varies
@METRICS.register("eff", config=EffConfig, keys=("eff/*",),
                  deterministic=("eff/params_*", "eff/gflops_per_frame*", "eff/peak_mem_mb"), higher=("eff/frames_per_s*",))
@torch.enable_grad()  # it times training steps of a copy
def efficiency_family(inputs: EvalInputs, cfg: EffConfig) -> FamilyResult:
    """Parameters, GFLOPs per frame, peak memory and frames/s of one training step on a copy of the model."""
    lam = inputs.lam
    frames = None
    if inputs.frames_test is not None:  # the clip size of the test frames
        frames = (cfg.batch_size, lam.dims.frames, *inputs.frames_test.shape[2:])
    try:
        values = efficiency(lam, Clip(frames, batch_size=cfg.batch_size), inputs.device, warmup=cfg.warmup,
                            steps=cfg.steps)
    except ValueError as err:
        return FamilyResult(notes=[f"eff/*: not reported: {err}"])
    notes = []
    if inputs.device.type != "cuda":
        notes.append("eff/peak_mem_mb: on CPU, tensors alive before the step plus the peak of live CPU allocations "
                     "during one step (PyTorch profiler), not process RSS")
    return FamilyResult(values, notes=notes)
