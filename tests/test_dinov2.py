"""The DINOv2 path on a tiny random model saved locally (no download)."""
import pytest
import torch

from registry import ConfigError


def test_tiny_dinov2_from_a_local_folder(tmp_path, tiny):
    from transformers import Dinov2Config, Dinov2Model

    from zoo.config import build_lam

    config = Dinov2Config(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64,
                          patch_size=4, image_size=16)
    Dinov2Model(config).save_pretrained(tmp_path / "dino")
    cfg = tiny("encoder=dinov2", f"encoder.model={tmp_path / 'dino'}", "encoder.patch_size=4")
    lam = build_lam(cfg)
    d = lam.dims
    frames = torch.randint(0, 256, (2, d.frames, 3, 40, 40), dtype=torch.uint8)  # resized to grid*patch = 16
    f = lam.encode(frames)
    assert f.shape == (2, d.frames, d.patches, d.feat)
    assert not any(p.requires_grad for p in lam.encoder.parameters())


def test_missing_dinov2_weights_is_one_clear_error(tmp_path, tiny):
    from zoo.config import build_lam

    cfg = tiny("encoder=dinov2", f"encoder.model={tmp_path / 'nowhere'}")
    with pytest.raises(ConfigError, match="neither a local directory nor in the Hugging Face cache"):
        build_lam(cfg)
