"""The paper's evaluation metrics (DESIGN.md section 4), one module per family, and `evaluate` to run them.

Every metric function takes tensors or arrays (never the global config) and returns {MLflow metric key: float};
every figure function returns PNG bytes.

    probe.py        linear_probe                      probe/mse, probe/mse_std, probe/r2, probe/r2_std, and the
                                                      references probe/r2_random_idm, probe/r2_delta_f
    utilization.py  utilization                       util/U@h, util/E_action@h, util/E_constant@h
    rollout.py      rollout_mse                       rollout/mse@k, rollout/mse@k_std, tf/mse, tf/mse_std
    spectrum.py     rankme, spectrum_figure           spectrum/rankme, spectrum/rankme_random_idm, spectrum.png
    efficiency.py   efficiency                        eff/params_trainable, eff/params_frozen, eff/gflops_per_frame
                                                      (+ _encoder, _lam), eff/peak_mem_mb, eff/frames_per_s
    figures.py      attention_heatmap, umap_figure    figures attention.png, umap.png
    ssim.py         ssim, video_ssim                  video/ssim@k (pixel decoders only)
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from registry import closest
from zoo.metrics.common import DEFAULT_HORIZONS, chunks, model_device, valid_horizons
from zoo.metrics.efficiency import efficiency
from zoo.metrics.figures import attention_heatmap, umap_figure
from zoo.metrics.probe import delta_f_inputs, linear_probe
from zoo.metrics.rollout import (
    feature_errors,
    rollout_from_errors,
    rollout_mse,
    teacher_forcing_errors,
    teacher_forcing_from_errors,
)
from zoo.metrics.spectrum import rankme, spectrum_figure, spectrum_metrics
from zoo.metrics.ssim import ssim, video_ssim, video_ssim_from_scores, video_ssim_per_frame
from zoo.metrics.utilization import state_mse, utilization, utilization_from_errors

# "planning" is run by zoo.planning from train.final_metrics (it needs the config and an environment), not here
FAMILIES = ("probe", "util", "rollout", "spectrum", "eff", "attention", "umap", "ssim", "planning")

__all__ = [
    "FAMILIES",
    "attention_heatmap",
    "efficiency",
    "evaluate",
    "infer_latents",
    "linear_probe",
    "rankme",
    "rollout_mse",
    "spectrum_figure",
    "ssim",
    "umap_figure",
    "utilization",
    "utilization_from_errors",
    "video_ssim",
]


@torch.no_grad()
def infer_latents(lam, feats: torch.Tensor, chunk: int = 32) -> torch.Tensor:
    """Latent actions (N,T-1,dz) on the CPU for feature windows (N,T,P,D), in chunks on the LAM's device."""
    device = model_device(lam)
    return torch.cat([lam.latents(lam.states(feats[part].to(device).float())).cpu()
                      for part in chunks(len(feats), chunk)])


def _probe(lam, feats, z, actions, episodes, notes: list[str], seeds, method: str, epochs: int,
           chunk: int) -> dict[str, float]:
    """probe/* for the model's latents z (N,T',dz), with its references: a re-initialised IDM and raw Δf."""
    n, steps = z.shape[:2]
    actions = torch.as_tensor(np.asarray(actions, dtype=np.float64)).reshape(n * steps, -1)
    peak = float(actions.abs().max()) if actions.numel() else 0.0
    if peak > 1 + 1e-6:
        notes.append(f"probe/mse: actions reach |a| = {peak:.3g}, outside [-1, 1]: scale them "
                     "(zoo.metrics.probe.scale_to_unit) for the paper's protocol")
    episodes = np.arange(n) if episodes is None else np.asarray(episodes).reshape(-1)
    groups = np.repeat(episodes, steps)
    probe = lambda x, **kw: linear_probe(x, actions, seeds, groups=groups, method=method, epochs=epochs, **kw)
    values = probe(z.flatten(0, 1))
    z_random = infer_latents(lam.with_fresh_idm(), feats, chunk)
    values["probe/r2_random_idm"] = probe(z_random.flatten(0, 1))["probe/r2"]
    values["probe/r2_delta_f"] = linear_probe(delta_f_inputs(feats), actions, seeds, groups=groups,
                                              ridge="cv")["probe/r2"]
    return values


def _skipped(keys: str, horizons: Sequence[int], steps: int) -> list[str]:
    _, skip = valid_horizons(horizons, steps)
    if not skip:
        return []
    return [f"{keys}@{', '.join(map(str, skip))}: not reported: the windows have only {steps} transitions"]


def evaluate(lam, feats_train, feats_test, actions_test, labels_test, metrics: Sequence[str] = FAMILIES,
             device=None, *, episodes_test=None, horizons: Sequence[int] = DEFAULT_HORIZONS, probe_seeds: Sequence[int] = (0, 1, 2, 3),
             probe_method: str = "closed_form", probe_epochs: int = 5000, chunk: int = 32, spectrum_step: int = -1,
             frames_test=None, eff_kwargs: dict | None = None, umap_max_points: int = 5000, label_names=None,
             name: str = "lam") -> tuple[dict[str, float], dict[str, bytes], list[str]]:
    """Run the chosen metric families on held-out windows: (metrics, figures, notes).

    lam            a components.lam.LAM (or anything with its API); moved to `device` (default: where it already
                   is), evaluated in eval mode under no_grad, its train/eval mode restored afterwards.
    feats_train    (N,T,P,D) float features of training windows: their mean latent is the constant action c of
                   the utilization baseline (only needed for "util").
    feats_test     (N,T,P,D) float features of held-out windows; keep N moderate (the paper uses 1000); they are
                   processed in chunks of `chunk` windows on `device`.
    actions_test   (N,T-1,A) true actions scaled to [-1, 1], or None (then no probe, with a note).
    labels_test    (N,T-1) int true discrete actions for the UMAP colours, or None (then no UMAP, with a note).
    episodes_test  (N,) the episode of each test window: the probe's 80/20 split keeps episodes whole (default:
                   each window its own episode, right only for windows that share no frames).
    metrics        families, any of FAMILIES: probe, util, rollout, spectrum, eff, attention, umap, ssim.
    frames_test    optional (N,T,3,H,W) uint8 frames of the test windows: the SSIM targets for a pixel decoder,
                   the background of the attention figure, and the clip size for "eff".
    eff_kwargs     extra keyword arguments of `efficiency` (e.g. steps=, warmup=, image_size=).
    spectrum_step  which transition of each window gives the spectrum's one latent per window (default the last).

    Figures: spectrum.png, attention.png, umap.png. Notes: one line per metric not reported, saying why (no true
    actions, horizons longer than the windows, no attention maps in this IDM, umap-learn missing, no pixel
    decoder), plus how the CPU peak memory was measured.
    """
    metrics = list(dict.fromkeys(metrics))
    for m in metrics:
        if m not in FAMILIES:
            raise ValueError(f"unknown metric family '{m}': {closest(m, FAMILIES)}")
    want = set(metrics)
    device = torch.device(device) if device is not None else model_device(lam)
    lam.to(device)
    was_training = lam.training
    lam.eval()
    values: dict[str, float] = {}
    figures: dict[str, bytes] = {}
    notes: list[str] = []

    n, frames = int(feats_test.shape[0]), int(feats_test.shape[1])
    steps = frames - 1
    attn_fn = getattr(lam.idm, "attention", None)
    to_pixels = getattr(lam.decoder, "to_pixels", None)
    pixel_ssim = "ssim" in want and callable(to_pixels) and frames_test is not None
    z_mean = None
    if "util" in want:
        if feats_train is None or len(feats_train) == 0:
            notes.append("util/*: not reported: no training windows for the mean latent of the constant baseline")
            want.discard("util")
        else:
            z_mean = infer_latents(lam, feats_train, chunk).flatten(0, -2).mean(0).to(device)

    try:
        z_parts, err_act, err_const, err_feat, err_tf, ssim_parts, attn = [], [], [], [], [], [], None
        with torch.no_grad():
            for part in chunks(n, chunk):
                f = feats_test[part].to(device).float()
                s = lam.states(f)
                z = lam.latents(s)
                z_parts.append(z.cpu())
                if want & {"util", "rollout"} or pixel_ssim:
                    s_hat = lam.rollout(s[:, 0], z)
                    if "util" in want:
                        err_act.append(state_mse(s_hat, s).cpu())
                        err_const.append(state_mse(lam.rollout(s[:, 0], z_mean.expand_as(z)), s).cpu())
                    if "rollout" in want:
                        err_feat.append(feature_errors(lam, f, s_hat).cpu())
                        err_tf.append(teacher_forcing_errors(lam, f).cpu())
                    if pixel_ssim:
                        pixels = to_pixels(lam.decoder(s_hat, f[:, 0]))
                        ssim_parts.append(video_ssim_per_frame(pixels, frames_test[part][:, 1:].to(device)))
                if "attention" in want and attn is None and callable(attn_fn):
                    attn = attn_fn(s[:1, :-1], s[:1, 1:])[0].cpu()  # (T',M,P) of the first window
        z_test = torch.cat(z_parts)  # (N,T-1,dz)

        if "probe" in want:
            if actions_test is None:
                notes.append("probe/mse: not reported: no ground-truth actions for the test windows")
            else:
                try:
                    values.update(_probe(lam, feats_test, z_test, actions_test, episodes_test, notes, probe_seeds,
                                         probe_method, probe_epochs, chunk))
                except ValueError as err:
                    notes.append(f"probe/mse: not reported: {err}")

        if "util" in want:
            values.update(utilization_from_errors(torch.cat(err_act), torch.cat(err_const), horizons))
            notes += _skipped("util/{U,E_action,E_constant}", horizons, steps)

        if "rollout" in want:
            values.update(rollout_from_errors(torch.cat(err_feat), horizons))
            values.update(teacher_forcing_from_errors(torch.cat(err_tf)))
            notes += _skipped("rollout/mse", horizons, steps)

        if "spectrum" in want:
            z_one = z_test[:, spectrum_step]  # one latent per window, as the paper's 1000 x dz matrix
            values.update(spectrum_metrics(z_one))
            z_random = infer_latents(lam.with_fresh_idm(), feats_test, chunk)[:, spectrum_step]
            values["spectrum/rankme_random_idm"] = spectrum_metrics(z_random)["spectrum/rankme"]
            figures["spectrum.png"] = spectrum_figure({name: z_one})
            if n - 1 < z_one.shape[-1]:
                notes.append(f"spectrum/rankme: only {n} windows for dz={z_one.shape[-1]}: the rank is at most "
                             f"{n - 1}")

        if "attention" in want:
            if attn is None:
                notes.append(f"attention.png: not drawn: the IDM ({type(lam.idm).__name__}) has no "
                             "attention(s_prev, s_next) method (only AQ-IDM's action queries attend to patches)")
            else:
                background = frames_test[0] if frames_test is not None else None
                figures["attention.png"] = attention_heatmap(attn, lam.dims.grid, frames=background)

        if "umap" in want:
            if labels_test is None:
                notes.append("umap.png: not drawn: no true discrete action labels for the test windows")
            else:
                labels = np.asarray(labels_test).reshape(-1)
                try:
                    figures["umap.png"] = umap_figure(z_test.flatten(0, 1), labels, label_names=label_names,
                                                      max_points=umap_max_points)
                except (ImportError, ValueError) as err:
                    notes.append(f"umap.png: not drawn: {err}")

        if "ssim" in want:
            if pixel_ssim:
                values.update(video_ssim_from_scores(np.concatenate(ssim_parts), horizons))
                notes += _skipped("video/ssim", horizons, steps)
            elif not callable(to_pixels):
                notes.append(f"video/ssim: not reported: the decoder ({type(lam.decoder).__name__}) decodes to "
                             "encoder features, not pixels; SSIM needs a pixel decoder (a decoder.to_pixels method)")
            else:
                notes.append("video/ssim: not reported: no true frames (frames_test) to compare the decoded "
                             "frames with")
    finally:
        lam.train(was_training)

    if "eff" in want:
        kwargs = dict(eff_kwargs or {})
        if frames_test is not None and "frames" not in kwargs:
            kwargs["frames"] = (1, lam.dims.frames, *frames_test.shape[2:])
        try:
            values.update(efficiency(lam, device=device, **kwargs))
            if device.type != "cuda":
                notes.append("eff/peak_mem_mb: on CPU, tensors alive before the step plus the peak of live CPU "
                             "allocations during one step (PyTorch profiler), not process RSS")
        except ValueError as err:
            notes.append(f"eff/*: not reported: {err}")
    return values, figures, notes
