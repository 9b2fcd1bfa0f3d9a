"""Offline default encoder: a frozen random projection of pixel patches (no weights to download)."""
from __future__ import annotations

import dataclasses
import hashlib
import json

import torch
from torch import nn

from registry import ENCODERS, Dims


@dataclasses.dataclass
class PatchEncoderConfig:
    patch_size: int = 16  # image side = dims.grid * patch_size
    seed: int = 0  # the projection is a pure function of the seed, so features are cacheable


@ENCODERS.register("patch", config=PatchEncoderConfig)
class PatchEncoder(nn.Module):
    """Frozen orthogonal random projection of each pixel patch to D dims; offline and deterministic."""

    def __init__(self, cfg: PatchEncoderConfig, dims: Dims):
        super().__init__()
        self.cfg, self.dims = cfg, dims
        self.image_size = dims.grid * cfg.patch_size
        pixels = 3 * cfg.patch_size**2
        gen = torch.Generator().manual_seed(cfg.seed)
        # Orthogonal columns keep distances between patches (up to the truncated dims), unlike plain Gaussian. On one
        # thread: a multi-threaded QR sums in another order, so two processes (a worker node and `zoo eval` elsewhere)
        # would build slightly different encoders and cache different features under one key. On the CPU, where its
        # generator is, whatever device the model is built under (a meta-device build would run Python references).
        n = max(pixels, dims.feat)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            basis, _ = torch.linalg.qr(torch.randn(n, n, generator=gen, device="cpu"))
        finally:
            torch.set_num_threads(threads)
        self.register_buffer("proj", basis[:pixels, : dims.feat].contiguous() * (n / dims.feat) ** 0.5,
                             persistent=False)
        self.requires_grad_(False)

    def cache_key(self) -> str:
        spec = {"encoder": "patch", **dataclasses.asdict(self.cfg), "feat": self.dims.feat, "grid": self.dims.grid}
        return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]

    @torch.no_grad()
    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        B, T, C, H, W = frames.shape
        if (H, W) != (self.image_size, self.image_size):
            raise ValueError(f"patch encoder expects {self.image_size}x{self.image_size} frames, got {H}x{W}: "
                             f"set data.image_size={self.image_size} or encoder.patch_size")
        x = (frames.float() / 255.0 - 0.5) / 0.25
        p, g = self.cfg.patch_size, self.dims.grid
        # (B,T,C,g,p,g,p) -> (B,T,g,g,C,p,p): row-major patches, each flattened
        x = x.reshape(B, T, C, g, p, g, p).permute(0, 1, 3, 5, 2, 4, 6).reshape(B, T, g * g, C * p * p)
        return x @ self.proj
