"""SSIM on decoded RGB frames (paper App. B.6; docs/design.md section 4 "video metrics where a pixel decoder exists").

Only a pixel decoder produces frames to compare. None of the registered decoders do (they decode to encoder
features), so `evaluate` reports `video/ssim@k` only when the LAM's decoder has a `to_pixels(f_hat) -> (B,T',3,H,W)`
method in [0,1] and true frames are given; otherwise it says in its notes why SSIM is absent. LPIPS needs
downloaded network weights and is not computed.

`ssim` is the standard SSIM of Wang et al. (2004): an 11x11 Gaussian window with sigma 1.5, K1 = 0.01, K2 = 0.03,
population (co)variances, the mean SSIM map over the valid region (no padding) and over channels. It is written in
torch (batched, on any device) and gives the same numbers as scikit-image's
`structural_similarity(gaussian_weights=True, sigma=1.5, use_sample_covariance=False, channel_axis=...)`;
`backend="skimage"` calls scikit-image itself (tests check the two agree).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from registry import METRICS
from zoo.metrics.common import DEFAULT_HORIZONS, HorizonsConfig, skipped_note, valid_horizons
from zoo.metrics.family import EvalInputs, FamilyResult

WINDOW, SIGMA, K1, K2 = 11, 1.5, 0.01, 0.03


def _as_images(x) -> tuple[torch.Tensor, float]:
    """(...,C,H,W) -> float64 (N,C,H,W) and the default data range (255 for uint8, else 1)."""
    t = torch.as_tensor(x)
    if t.dim() < 3:
        raise ValueError(f"ssim: expected images (...,C,H,W), got shape {tuple(t.shape)}")
    rng = 255.0 if t.dtype == torch.uint8 else 1.0
    return t.reshape(-1, *t.shape[-3:]).to(torch.float64), rng


def ssim_map_mean(a: torch.Tensor, b: torch.Tensor, data_range: float) -> torch.Tensor:
    """Mean SSIM per image (N,) of float (N,C,H,W) images, averaged over the valid region and channels."""
    if a.shape != b.shape:
        raise ValueError(f"ssim: shapes differ, {tuple(a.shape)} vs {tuple(b.shape)}")
    if min(a.shape[-2:]) < WINDOW:
        raise ValueError(f"ssim: images must be at least {WINDOW}x{WINDOW}, got {tuple(a.shape[-2:])}")
    coords = torch.arange(WINDOW, dtype=a.dtype, device=a.device) - WINDOW // 2
    g = torch.exp(-coords**2 / (2 * SIGMA**2))
    g = g / g.sum()
    channels = a.shape[1]
    kernel = (g[:, None] * g[None, :]).expand(channels, 1, WINDOW, WINDOW).contiguous()

    def blur(x):
        return F.conv2d(x, kernel, groups=channels)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    c1, c2 = (K1 * data_range) ** 2, (K2 * data_range) ** 2
    s = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))
    return s.flatten(1).mean(1)


def ssim(a, b, data_range: float | None = None, backend: str = "torch") -> float:
    """Mean SSIM over images a, b (...,C,H,W), uint8 (range 255) or float (range 1 unless data_range is given)."""
    if backend == "skimage":
        return ssim_skimage(a, b, data_range)
    if backend != "torch":
        raise ValueError(f"ssim backend '{backend}' is unknown: use torch or skimage")
    a, rng = _as_images(a)
    b, _ = _as_images(b)
    return float(ssim_map_mean(a, b.to(a.device), data_range or rng).mean())


def ssim_skimage(a, b, data_range: float | None = None) -> float:
    """The same mean SSIM through scikit-image's structural_similarity (ImportError if it is not installed)."""
    try:
        from skimage.metrics import structural_similarity
    except ImportError as err:
        raise ImportError(f"backend='skimage' needs scikit-image: pip install scikit-image ({err})") from None
    a_t, rng = _as_images(a)
    b_t, _ = _as_images(b)
    scores = [structural_similarity(x, y, data_range=data_range or rng, channel_axis=0, gaussian_weights=True,
                                    sigma=SIGMA, use_sample_covariance=False)
              for x, y in zip(a_t.cpu().numpy(), b_t.cpu().numpy(), strict=True)]
    return float(np.mean(scores))


def video_ssim_per_frame(pred, true, data_range: float | None = None) -> np.ndarray:
    """Per-frame SSIM (N,T') of predicted frames (N,T',C,H,W) against the true ones."""
    p, rng = _as_images(pred)
    t, _ = _as_images(true)
    n, steps = (int(x) for x in torch.as_tensor(pred).shape[:2])
    return ssim_map_mean(p, t.to(p.device), data_range or rng).reshape(n, steps).cpu().numpy()


def video_ssim_from_scores(per_frame, horizons: Sequence[int] = DEFAULT_HORIZONS) -> dict[str, float]:
    """`video/ssim@k` from per-frame SSIM (N,T'): the mean over the first k frames, then over videos."""
    per_frame = np.asarray(per_frame, dtype=np.float64)
    keep, _ = valid_horizons(horizons, per_frame.shape[1])
    return {f"video/ssim@{k}": float(per_frame[:, :k].mean(1).mean()) for k in keep}


def video_ssim(pred, true, horizons: Sequence[int] = DEFAULT_HORIZONS, data_range: float | None = None) -> dict:
    """`video/ssim@k` for predicted frames (N,T',C,H,W) against the true ones; k > T' is skipped."""
    return video_ssim_from_scores(video_ssim_per_frame(pred, true, data_range), horizons)


@METRICS.register("ssim", config=HorizonsConfig, keys=("video/ssim@*",), higher=("video/ssim_*",))
def ssim_family(inputs: EvalInputs, cfg: HorizonsConfig) -> FamilyResult:
    """SSIM of decoded rollout frames against the true frames (pixel decoders only)."""
    lam = inputs.lam
    to_pixels = getattr(lam.decoder, "to_pixels", None)
    if not callable(to_pixels):
        return FamilyResult(notes=[(f"video/ssim: not reported: the decoder ({type(lam.decoder).__name__}) decodes "
                                   "to encoder features, not pixels; SSIM needs a pixel decoder (a "
                                   "decoder.to_pixels method)")])
    if inputs.frames_test is None:
        return FamilyResult(notes=[("video/ssim: not reported: no true frames (frames_test) to compare the decoded "
                                   "frames with")])
    scores = []
    for part, f, s, z in inputs.windows():
        pixels = to_pixels(lam.decoder(lam.rollout(s[:, 0], z), f[:, 0]))
        scores.append(video_ssim_per_frame(pixels, inputs.frames_test[part][:, 1:].to(inputs.device)))
    return FamilyResult(video_ssim_from_scores(np.concatenate(scores), cfg.horizons),
                        notes=skipped_note("video/ssim", cfg.horizons, inputs.steps))
