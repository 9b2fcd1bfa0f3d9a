"""zoo.metrics: the formulas on hand-built cases, the FLOP counter on analytic layers, evaluate() on a tiny LAM."""
import importlib.util
import math
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from registry import ConfigError
from zoo.metrics import EvalInputs, evaluate, load_families
from zoo.metrics.attention import attention_heatmap
from zoo.metrics.efficiency import Clip, efficiency, flop_counter
from zoo.metrics.probe import Fit, linear_probe, scale_to_unit, split_by_group
from zoo.metrics.rollout import feature_errors, rollout_from_errors, rollout_mse
from zoo.metrics.spectrum import normalised_log_spectrum, rankme, spectrum_figure
from zoo.metrics.ssim import ssim, video_ssim
from zoo.metrics.umap import umap_embedding, umap_figure
from zoo.metrics.utilization import utilization, utilization_from_errors

PNG = b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- utilization


class GainFDM(nn.Module):
    """A LAM stand-in whose rollout is s_{t+1} = s_t + gain * z_t (z broadcast over patches); gain 0 ignores z."""

    def __init__(self, gain: float):
        super().__init__()
        self.gain = gain

    def rollout(self, s_first, z):
        steps, s = [], s_first
        for t in range(z.shape[1]):
            s = s + self.gain * z[:, t, None, :]
            steps.append(s)
        return torch.stack(steps, 1)


def _true_dynamics(n=6, steps=5, patches=3, dim=4, seed=0):
    """States driven exactly by s_{t+1} = s_t + z_t, and those z."""
    gen = torch.Generator().manual_seed(seed)
    z = torch.randn(n, steps, dim, generator=gen)
    s0 = torch.randn(n, patches, dim, generator=gen)
    s = torch.cat([s0[:, None], s0[:, None] + z.cumsum(1)[:, :, None, :].expand(-1, -1, patches, -1)], 1)
    return s, z


def test_fdm_ignoring_z_has_zero_utilization():
    s, z = _true_dynamics()
    out = utilization(GainFDM(0.0), s, z, z.flatten(0, 1).mean(0), horizons=(1, 4, 8))
    assert set(out) == {f"util/{k}@{h}" for k in ("U", "E_action", "E_constant") for h in (1, 4)}  # 8 > T-1: skipped
    for h in (1, 4):
        assert out[f"util/E_constant@{h}"] > 0
        assert out[f"util/U@{h}"] == 0.0


def test_fdm_using_z_perfectly_has_full_utilization():
    s, z = _true_dynamics()
    out = utilization(GainFDM(1.0), s, z, z.flatten(0, 1).mean(0), horizons=(1, 4), chunk=4)
    for h in (1, 4):
        assert out[f"util/E_action@{h}"] < 1e-10
        assert out[f"util/E_constant@{h}"] > 0
        assert out[f"util/U@{h}"] == pytest.approx(100.0)


def test_utilization_matches_the_formula_by_hand():
    # one window, one patch, one state dim: s = 0, 1, 3 (actions 1, 2); the FDM applies half of each action
    s = torch.tensor([0.0, 1.0, 3.0]).view(1, 3, 1, 1)
    z = torch.tensor([1.0, 2.0]).view(1, 2, 1)
    out = utilization(GainFDM(0.5), s, z, torch.tensor([0.5]), horizons=(1, 2))
    # with z: s_hat = 0.5, 1.5 -> squared errors 0.25, 2.25; with c = 0.5: s_hat = 0.25, 0.5 -> 0.5625, 6.25
    e_act = {1: 0.25, 2: (0.25 + 2.25) / 2}
    e_const = {1: 0.5625, 2: (0.5625 + 6.25) / 2}
    for h in (1, 2):
        assert out[f"util/E_action@{h}"] == pytest.approx(e_act[h])
        assert out[f"util/E_constant@{h}"] == pytest.approx(e_const[h])
        assert out[f"util/U@{h}"] == pytest.approx((e_const[h] - e_act[h]) / e_const[h] * 100)
    assert out["util/U@1"] == pytest.approx(55.5555555)


def test_utilization_from_errors_averages_windows_then_steps():
    err_a = np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]])
    err_c = np.array([[2.0, 4.0, 6.0], [4.0, 4.0, 4.0]])
    out = utilization_from_errors(err_a, err_c, horizons=(1, 3, 15))
    assert out["util/E_action@1"] == 2.0 and out["util/E_constant@1"] == 3.0
    assert out["util/U@1"] == pytest.approx(100 / 3)
    assert out["util/U@3"] == pytest.approx((4.0 - 2.0) / 4.0 * 100)
    assert "util/U@15" not in out


# ---------------------------------------------------------------- probe


def test_linear_probe_recovers_a_linear_map():
    gen = np.random.default_rng(0)
    z = gen.normal(size=(300, 12)) * gen.uniform(0.1, 5, size=12) + 3.0  # unstandardised on purpose
    w, b = gen.normal(size=(12, 3)), gen.normal(size=3)
    actions = scale_to_unit(z @ w + b)
    assert actions.min() == pytest.approx(-1) and actions.max() == pytest.approx(1)
    groups = np.repeat(np.arange(60), 5)  # 60 windows of 5 transitions
    out = linear_probe(z, actions, groups=groups)
    assert set(out) == {"probe/mse", "probe/mse_std", "probe/r2", "probe/r2_std"}
    assert out["probe/mse"] < 1e-10 and out["probe/r2"] == pytest.approx(1.0)
    sgd = linear_probe(z, actions, seeds=(0, 1), groups=groups, fit=Fit(method="sgd", epochs=60))
    assert sgd["probe/mse"] < 1e-3


def test_linear_probe_on_unrelated_latents_is_poor():
    gen = np.random.default_rng(1)
    out = linear_probe(gen.normal(size=(400, 4)), gen.uniform(-1, 1, size=(400, 2)))
    assert 0.25 < out["probe/mse"] < 0.45  # the variance of U(-1, 1) is 1/3
    assert -0.1 < out["probe/r2"] < 0.02  # chance: no better than the test mean


def test_probe_r2_is_one_minus_mse_over_target_variance():
    gen = np.random.default_rng(2)
    z = gen.normal(size=(600, 3))
    actions = np.clip(0.5 * z[:, :2] + 0.3 * gen.normal(size=(600, 2)), -1, 1)
    out = linear_probe(z, actions, seeds=(0,), groups=np.repeat(np.arange(120), 5))
    _, test = split_by_group(np.repeat(np.arange(120), 5), 0.2, seed=0)
    assert out["probe/r2"] == pytest.approx(1 - out["probe/mse"] / actions[test].var(0).mean())
    assert 0.5 < out["probe/r2"] < 0.9


def test_probe_split_by_episode_removes_the_overlap_leak():
    """Overlapping windows of one episode share transitions: split by window, a probe that memorises them scores
    on the test side; split by episode, it cannot."""
    gen = np.random.default_rng(4)
    episodes, length, frames = 20, 12, 6
    code = gen.normal(size=(episodes, length, 256))  # a transition's id, unrelated to its action
    action = gen.uniform(-1, 1, size=(episodes, length, 1))
    z, y, window, episode = [], [], [], []
    for e in range(episodes):
        for start in range(length - frames + 1):  # stride-1 windows
            z.append(code[e, start:start + frames - 1])
            y.append(action[e, start:start + frames - 1])
            window.append(np.full(frames - 1, len(window)))
            episode.append(np.full(frames - 1, e))
    z, y = np.concatenate(z), np.concatenate(y)
    by_window = linear_probe(z, y, groups=np.concatenate(window))
    by_episode = linear_probe(z, y, groups=np.concatenate(episode))
    assert by_window["probe/r2"] > 0.3  # leaked: the test windows' transitions were seen in training
    assert by_episode["probe/r2"] < 0.0


def test_delta_f_inputs_hold_a_linear_motion_signal():
    from zoo.metrics.probe import delta_f_inputs

    gen = torch.Generator().manual_seed(0)
    n, T, P, D = 40, 5, 4, 24
    feats = torch.randn(n, 1, P, D, generator=gen).expand(n, T, P, D).clone()
    velocity = torch.rand(n, T - 1, 1, generator=gen) * 2 - 1
    direction = torch.randn(P, D, generator=gen)
    feats[:, 1:] += torch.cumsum(velocity[..., None] * direction, dim=1)  # Δf_t = v_t * direction
    x = delta_f_inputs(feats, per_patch=3)
    assert x.shape == (n * (T - 1), P * 3)
    out = linear_probe(x, velocity.reshape(-1, 1).numpy(), groups=np.repeat(np.arange(n), T - 1), fit=Fit(ridge="cv"))
    assert out["probe/r2"] > 0.99


def test_probe_split_keeps_windows_whole():
    groups = np.repeat(np.arange(10), 4)
    train, test = split_by_group(groups, 0.2, seed=3)
    assert test.sum() == 8 and not (train & test).any() and (train | test).all()
    assert not set(groups[train]) & set(groups[test])


# ---------------------------------------------------------------- spectrum


def test_rankme_of_known_rank():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(500, 5, generator=gen, dtype=torch.float64)
    q, _ = torch.linalg.qr(x - x.mean(0))  # 5 orthonormal, zero-mean directions
    basis, _ = torch.linalg.qr(torch.randn(32, 5, generator=gen, dtype=torch.float64))
    z = 3.0 * q @ basis.T + 7.0  # rank 5, equal singular values, an offset that centring removes
    assert rankme(z) == pytest.approx(5.0, abs=0.01)
    assert rankme(torch.randn(4000, 16, generator=gen)) > 15.0
    low = torch.randn(1000, 3, generator=gen) @ torch.randn(3, 32, generator=gen)
    assert 2.0 < rankme(low) <= 3.01
    curve = normalised_log_spectrum(z)
    assert curve[0] == 0.0 and np.allclose(curve[:5], 0.0, atol=1e-9) and curve[5] < -20


def test_spectrum_figure_is_png():
    png = spectrum_figure({"a": torch.randn(50, 8), "b": torch.randn(50, 8) * torch.arange(1, 9)})
    assert png.startswith(PNG)


# ---------------------------------------------------------------- rollout


def test_rollout_from_errors_by_hand():
    out = rollout_from_errors(np.array([[1.0, 3.0], [3.0, 5.0]]), horizons=(1, 2, 4))
    assert out == {"rollout/mse@1": 2.0, "rollout/mse@1_std": 1.0, "rollout/mse@2": 3.0, "rollout/mse@2_std": 1.0}


def test_rollout_first_step_equals_teacher_forcing(tiny_lam):
    lam, feats = tiny_lam
    with torch.no_grad():
        s = lam.states(feats)
        z = lam.latents(s)
        roll = feature_errors(lam, feats, lam.rollout(s[:, 0], z))
        tf = (lam(feats).f_hat - feats[:, 1:]).pow(2).flatten(2).mean(-1)
    assert torch.allclose(roll[:, 0], tf[:, 0], atol=1e-6)  # the first rollout step is a teacher-forced step
    out = rollout_mse(lam, feats, horizons=(1, 3), chunk=2)
    assert out["rollout/mse@1"] == pytest.approx(float(roll[:, 0].mean()), rel=1e-5)
    assert out["tf/mse"] == pytest.approx(float(tf.mean()), rel=1e-5)


# ---------------------------------------------------------------- FLOPs and efficiency


def _flops(fn) -> int:
    with flop_counter() as counter:
        fn()
    return counter.get_total_flops()


def test_linear_flops_forward_and_backward_are_analytic():
    batch, d_in, d_out = 8, 24, 10
    layer = nn.Linear(d_in, d_out)
    x = torch.randn(batch, d_in, requires_grad=True)
    forward = 2 * batch * d_in * d_out  # one multiply-add per weight per sample; the bias add is not counted
    assert _flops(lambda: layer(x)) == forward
    # backward: grad input (grad_out @ W) and grad weight (grad_out^T @ x), each one forward's worth
    assert _flops(lambda: layer(x).sum().backward()) == 3 * forward
    x_const = torch.randn(batch, d_in)  # no input gradient: only the weight gradient
    assert _flops(lambda: layer(x_const).sum().backward()) == 2 * forward


def test_depthwise_conv_backward_is_counted_with_groups():
    conv = nn.Conv3d(6, 6, 3, padding=1, groups=6)
    x = torch.randn(1, 6, 4, 5, 5, requires_grad=True)
    forward = 2 * x.numel() * 27  # each output element: 27 multiply-adds over its own channel
    assert _flops(lambda: conv(x)) == forward
    assert _flops(lambda: conv(x).sum().backward()) == 3 * forward  # torch alone counts the weight grad x6


def test_cpu_attention_is_counted():
    # equal head dims: CPU runs its fused flash kernel, which torch's counter alone counts as 0 FLOPs
    q, k, v = (torch.randn(2, 3, n, 8, requires_grad=True) for n in (7, 5, 5))
    forward = 2 * 6 * 7 * 5 * (8 + 8)  # QK^T and AV
    assert _flops(lambda: F.scaled_dot_product_attention(q, k, v)) == forward
    backward = 2 * 6 * 7 * 5 * (3 * 8 + 2 * 8)  # recomputed scores, dV, dP, dQ, dK (the CUDA kernels' formula)
    assert _flops(lambda: F.scaled_dot_product_attention(q, k, v).sum().backward()) == forward + backward
    mask = torch.ones(7, 5, dtype=torch.bool).tril()
    assert _flops(lambda: F.scaled_dot_product_attention(q, k, v, attn_mask=mask)) == forward  # masks count full


def test_efficiency_on_a_tiny_lam(tiny):
    from zoo.config import build_lam

    torch.manual_seed(0)
    lam = build_lam(tiny())
    before = [p.detach().clone() for p in lam.parameters()]
    out = efficiency(lam, warmup=1, steps=2)
    assert set(out) == {"eff/params_trainable", "eff/params_frozen", "eff/gflops_per_frame",
                        "eff/gflops_per_frame_encoder", "eff/gflops_per_frame_lam", "eff/peak_mem_mb",
                        "eff/frames_per_s"}
    assert out["eff/params_trainable"] == sum(lam.part_params(trainable_only=True).values())
    assert out["eff/gflops_per_frame"] == pytest.approx(out["eff/gflops_per_frame_encoder"]
                                                        + out["eff/gflops_per_frame_lam"])
    assert out["eff/gflops_per_frame_encoder"] > 0 and out["eff/gflops_per_frame_lam"] > 0
    assert 0 < out["eff/peak_mem_mb"] < 1000 and out["eff/frames_per_s"] > 0
    assert all(torch.equal(a, b) for a, b in zip(before, lam.parameters(), strict=True))  # measured on a copy
    assert all(p.grad is None for p in lam.parameters())
    lam.freeze(["adapter", "idm"])
    frozen = efficiency(lam, warmup=1, steps=1)
    assert frozen["eff/params_frozen"] == sum(p.numel() for p in [*lam.adapter.parameters(), *lam.idm.parameters(),
                                                                  *lam.bottleneck.parameters()])
    assert frozen["eff/gflops_per_frame_lam"] < out["eff/gflops_per_frame_lam"]  # no weight grads for frozen parts
    d = lam.dims
    features = efficiency(lam, Clip(frames=(1, d.frames, d.patches, d.feat)), warmup=1, steps=1)  # encoder skipped
    assert features["eff/gflops_per_frame_encoder"] == 0
    assert features["eff/gflops_per_frame_lam"] == pytest.approx(frozen["eff/gflops_per_frame_lam"])


# ---------------------------------------------------------------- SSIM and figures


def test_ssim_identity_noise_and_skimage_agreement():
    gen = torch.Generator().manual_seed(0)
    img = torch.rand(2, 3, 24, 20, generator=gen)
    noisy = (img + 0.2 * torch.randn(img.shape, generator=gen)).clamp(0, 1)
    assert ssim(img, img) == pytest.approx(1.0)
    assert 0 < ssim(img, noisy) < 0.9
    uint8 = (img * 255).round().to(torch.uint8)
    assert ssim(uint8, uint8) == pytest.approx(1.0)
    pytest.importorskip("skimage")
    assert ssim(img, noisy) == pytest.approx(ssim(img, noisy, backend="skimage"), abs=1e-6)
    video = video_ssim(noisy[None].expand(2, -1, -1, -1, -1), img[None].expand(2, -1, -1, -1, -1), horizons=(1, 2, 4))
    assert set(video) == {"video/ssim@1", "video/ssim@2"}


def test_attention_heatmap_is_png():
    attn = torch.rand(3, 2, 16).softmax(-1)
    assert attention_heatmap(attn, grid=4).startswith(PNG)
    frames = torch.randint(0, 256, (4, 3, 32, 32), dtype=torch.uint8)
    assert attention_heatmap(attn, grid=4, frames=frames, mode="mean").startswith(PNG)
    with pytest.raises(ValueError):
        attention_heatmap(attn, grid=3)


@pytest.mark.slow  # umap-learn JIT-compiles for ~20 s of CPU; the other tests embed with quick_umap's PCA
def test_umap_separates_well_separated_clusters_and_draws_them():
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(3), 40)
    z = rng.normal(size=(len(labels), 8)) * 0.3 + np.eye(3, 8)[labels] * 5
    emb = umap_embedding(z)
    assert emb.shape == (len(z), 2) and np.isfinite(emb).all()
    distances = np.linalg.norm(emb[:, None] - emb[None], axis=-1) + np.eye(len(z)) * 1e9
    assert (labels[distances.argmin(1)] == labels).mean() > 0.95  # each point's 2-D neighbour is of its cluster
    assert umap_figure(z, labels).startswith(PNG)


def test_umap_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "umap", None)  # makes `import umap` raise ImportError
    with pytest.raises(ConfigError, match=r"umap-learn.*pip install 'lam-zoo\[umap\]'"):
        umap_embedding(np.random.default_rng(0).normal(size=(20, 4)))


# ---------------------------------------------------------------- evaluate on a tiny real LAM


@pytest.fixture
def tiny_lam(tiny):
    from zoo.config import build_lam

    torch.manual_seed(0)
    lam = build_lam(tiny()).eval()
    d = lam.dims
    return lam, torch.randn(5, d.frames, d.patches, d.feat)


def _data(lam, n=12, seed=0):
    gen = torch.Generator().manual_seed(seed)
    d = lam.dims
    feats = torch.randn(n, d.frames, d.patches, d.feat, generator=gen)
    actions = torch.rand(n, d.frames - 1, 2, generator=gen) * 2 - 1
    labels = torch.randint(0, 4, (n, d.frames - 1), generator=gen)
    return feats, actions, labels


def test_evaluate_reports_every_key_and_figure(tiny, quick_umap):
    from zoo.config import build_lam

    torch.manual_seed(0)
    lam = build_lam(tiny())  # act_lam: AQ-IDM, AT-FDM, initial-frame fusion decoder
    lam.train()
    feats_train, _, _ = _data(lam, 8, seed=1)
    feats, actions, labels = _data(lam)
    steps = lam.dims.frames - 1
    horizons = {"horizons": [1, steps, 15]}
    families = [f for f in load_families() if f != "planning"]  # planning needs a run config and environments
    inputs = EvalInputs(lam, feats, feats_train, actions, labels, chunk=5, device="cpu")
    values, figures, notes = evaluate(inputs, families,
                                      {"util": horizons, "rollout": horizons, "eff": {"warmup": 1, "steps": 1}})
    expected = {"probe/mse", "probe/mse_std", "probe/r2", "probe/r2_std", "probe/r2_random_idm", "probe/r2_delta_f",
                "tf/mse", "tf/mse_std", "spectrum/rankme", "spectrum/rankme_random_idm",
                "eff/params_trainable", "eff/params_frozen", "eff/gflops_per_frame", "eff/gflops_per_frame_encoder",
                "eff/gflops_per_frame_lam", "eff/peak_mem_mb", "eff/frames_per_s"}
    for h in (1, steps):
        expected |= {f"util/U@{h}", f"util/E_action@{h}", f"util/E_constant@{h}", f"rollout/mse@{h}",
                     f"rollout/mse@{h}_std"}
    assert set(values) == expected
    assert all(isinstance(v, float) and math.isfinite(v) for v in values.values())
    has_umap = importlib.util.find_spec("umap") is not None
    assert set(figures) == {"spectrum.png", "attention.png"} | ({"umap.png"} if has_umap else set())
    assert has_umap or any(n.startswith("umap.png: not drawn") and "lam-zoo[umap]" in n for n in notes)
    assert all(png.startswith(PNG) for png in figures.values())
    assert any(n.startswith("util/{U,E_action,E_constant}@15") for n in notes)
    assert any(n.startswith("rollout/mse@15") for n in notes)
    assert any(n.startswith("video/ssim") and "pixel decoder" in n for n in notes)
    assert lam.training  # mode restored

    # the utilization and rollout values equal the standalone functions' on the same latents
    lam.eval()
    with torch.no_grad():
        s = lam.states(feats)
        z = lam.latents(s)
        z_mean = lam.latents(lam.states(feats_train)).flatten(0, 1).mean(0)
    alone = utilization(lam, s, z, z_mean, horizons=(1, steps))
    for key, value in alone.items():  # U is a small difference of float32 errors: compare it absolutely
        assert values[key] == pytest.approx(value, rel=1e-5, abs=1e-3 if key.startswith("util/U@") else 1e-9)


def test_evaluate_notes_what_it_cannot_report(tiny):
    from zoo.config import build_lam

    torch.manual_seed(0)
    lam = build_lam(tiny("idm=deepconv", "fdm=add"))
    feats, _, _ = _data(lam, 6)
    values, figures, notes = evaluate(EvalInputs(lam, feats), ["probe", "util", "attention", "umap", "ssim"])
    assert values == {} and figures == {}
    text = "\n".join(notes)
    for expected in ("probe/mse: not reported", "util/*: not reported", "attention.png: not drawn",
                     "umap.png: not drawn", "video/ssim: not reported"):
        assert expected in text
    with pytest.raises(ValueError, match="did you mean 'probe'"):
        evaluate(EvalInputs(lam, feats), ["prob"])


@pytest.mark.parametrize("family", load_families())
def test_each_family_runs_and_logs_only_the_keys_it_declares(family, tiny, quick_umap):
    """Iterates over the registry: a new family is covered here without new test code."""
    import fnmatch

    from registry import METRICS
    from zoo.config import build_lam

    run = tiny("eval.eff.warmup=0", "eval.eff.steps=1")
    torch.manual_seed(0)
    lam = build_lam(run)
    feats_train, _, _ = _data(lam, 8, seed=1)
    feats, actions, labels = _data(lam)
    inputs = EvalInputs(lam, feats, feats_train, actions, labels, chunk=5, run_config=run, device="cpu")
    values, figures, notes = evaluate(inputs, [family], run.eval.families)
    entry = METRICS.get(family)
    assert entry.doc and (values or figures or notes)
    for key in values:
        assert any(fnmatch.fnmatch(key, pattern) for pattern in entry.keys), f"{family} logs undeclared {key}"
    assert all(png.startswith(PNG) for png in figures.values())


def test_families_run_without_autograd_graphs(tiny, monkeypatch):
    """Rollouts under autograd kept a 15-step graph per chunk: 10 GB per trial at the cpu scale."""
    from zoo.config import build_lam

    lam = build_lam(tiny())
    seen = []
    rollout = lam.rollout
    monkeypatch.setattr(lam, "rollout", lambda *a, **k: seen.append(torch.is_grad_enabled()) or rollout(*a, **k))
    feats_train, _, _ = _data(lam, 8, seed=1)
    feats, actions, labels = _data(lam)
    evaluate(EvalInputs(lam, feats, feats_train, actions, labels, chunk=5, device="cpu"),
             ["util", "rollout", "probe", "spectrum"])
    assert seen and not any(seen)
