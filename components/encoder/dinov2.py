"""DINOv2 through `transformers`, loaded from a local directory or the Hugging Face cache (never downloaded)."""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from registry import ENCODERS, ConfigError, Dims, require

MEAN = (0.485, 0.456, 0.406)  # ImageNet statistics DINOv2 was trained with
STD = (0.229, 0.224, 0.225)


@dataclasses.dataclass
class DINOv2Config:
    model: str = "facebook/dinov2-base"  # a local directory, or a repo id already in the HF cache
    patch_size: int = 14  # frames are resized to dims.grid * patch_size


@ENCODERS.register("dinov2", config=DINOv2Config)
class DINOv2Encoder(nn.Module):
    """Frozen DINOv2 (transformers Dinov2Model); patch tokens only, CLS and registers dropped."""

    def __init__(self, cfg: DINOv2Config, dims: Dims):
        super().__init__()
        Dinov2Model = require("transformers", "dinov2", "the dinov2 encoder").Dinov2Model

        self.cfg, self.dims = cfg, dims
        local = Path(cfg.model).expanduser()
        try:
            self.model = Dinov2Model.from_pretrained(str(local) if local.exists() else cfg.model,
                                                     local_files_only=True)
        except (OSError, ValueError) as err:  # ValueError: not a valid repo id either
            raise ConfigError(f"encoder.model='{cfg.model}' is neither a local directory nor in the Hugging Face "
                              f"cache ({type(err).__name__}); save a Dinov2Model with save_pretrained and point "
                              "encoder.model at it, or use encoder=patch") from None
        hidden = self.model.config.hidden_size
        if hidden != dims.feat:
            raise ConfigError(f"encoder.model has hidden size {hidden} but dims.feat={dims.feat}: set dims.feat={hidden}")
        self.image_size = dims.grid * cfg.patch_size
        self.register_buffer("mean", torch.tensor(MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD).view(1, 3, 1, 1), persistent=False)
        self.requires_grad_(False)
        self.eval()

    def cache_key(self) -> str:
        weights = sum(float(p.double().sum()) for p in self.model.parameters())  # identifies the checkpoint
        spec = {"encoder": "dinov2", **dataclasses.asdict(self.cfg), "grid": self.dims.grid, "weights": weights}
        return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]

    @torch.no_grad()
    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        B, T = frames.shape[:2]
        x = frames.flatten(0, 1).float() / 255.0
        if x.shape[-1] != self.image_size or x.shape[-2] != self.image_size:
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear", antialias=True,
                              align_corners=False)
        tokens = self.model(pixel_values=(x - self.mean) / self.std).last_hidden_state
        patches = tokens[:, -self.dims.patches:]  # CLS and register tokens come first
        return patches.reshape(B, T, self.dims.patches, -1)
