"""Parametrised over the registry: a new component is tested by registering it and adding its YAML."""
import itertools

import pytest
import torch

import components  # noqa: F401
from registry import ADAPTERS, BOTTLENECKS, DECODERS, FDMS, IDMS, PROCESSORS, SLOTS
from zoo.config import CONF_DIR, build_lam, groups

PAIRS = list(itertools.product(IDMS.names(), FDMS.names()))


def _model(tiny, *overrides):
    torch.manual_seed(0)
    cfg = tiny(*overrides)
    lam = build_lam(cfg)
    return lam.dims, lam


def _random_head(lam):
    """Backbone FDMs start at ds_hat = 0 (zero-initialised head); the wiring tests need a head that passes signal."""
    out = getattr(lam.fdm, "out", None)
    if out is not None:
        torch.nn.init.normal_(out.weight, std=0.1)
    return lam


def _frames(lam, batch=2):
    size = lam.encoder.image_size
    return torch.randint(0, 256, (batch, lam.dims.frames, 3, size, size), dtype=torch.uint8)


def test_every_registered_component_has_a_yaml():
    for slot, reg in SLOTS.items():
        names = {str(component_node_name(slot, g)) for g in groups(slot)}
        assert set(reg.names()) <= names, f"{slot}: add zoo/conf/{slot}/<name>.yaml for {set(reg.names()) - names}"


def component_node_name(slot, group):
    from omegaconf import OmegaConf

    return OmegaConf.load(CONF_DIR / slot / f"{group}.yaml").name


@pytest.mark.parametrize("idm,fdm", PAIRS, ids=[f"{i}-{f}" for i, f in PAIRS])
def test_pair_trains_with_finite_gradients(tiny, idm, fdm):
    from components.losses import lam_loss

    d, lam = _model(tiny, f"idm={idm}", f"fdm={fdm}")
    frames = _frames(lam)
    f = lam.encode(frames)
    assert f.shape == (2, d.frames, d.patches, d.feat)
    out = lam(f)
    T1 = d.frames - 1
    assert out.s.shape == (2, d.frames, d.patches, d.state)
    assert out.z.shape == (2, T1, d.latent)
    assert out.ds_hat.shape == out.s_hat.shape == (2, T1, d.patches, d.state)
    assert out.f_hat.shape == (2, T1, d.patches, d.feat)
    loss, _ = lam_loss(out, tiny().loss)
    loss.backward()
    assert torch.isfinite(loss)
    for name, p in lam.named_parameters():
        if name.startswith("encoder."):
            assert p.grad is None, f"frozen encoder got a gradient: {name}"
        else:
            assert p.grad is not None and torch.isfinite(p.grad).all(), f"no or non-finite gradient: {name}"


@pytest.mark.parametrize("fdm", FDMS.names())
def test_fdm_uses_the_action(tiny, fdm):
    d, lam = _model(tiny, f"fdm={fdm}")
    _random_head(lam)
    s = torch.randn(2, d.frames - 1, d.patches, d.state)
    z = torch.randn(2, d.frames - 1, d.latent)
    with torch.no_grad():
        assert not torch.allclose(lam.fdm(s, z), lam.fdm(s, z + 1.0), atol=1e-6)


@pytest.mark.parametrize("fdm", FDMS.names())
def test_fdm_is_causal(tiny, fdm):
    d, lam = _model(tiny, f"fdm={fdm}")
    _random_head(lam)
    T1, t = d.frames - 1, 1
    s, z = torch.randn(2, T1, d.patches, d.state), torch.randn(2, T1, d.latent)
    s2, z2 = s.clone(), z.clone()
    s2[:, t + 1:] += torch.randn_like(s2[:, t + 1:])
    z2[:, t + 1:] += torch.randn_like(z2[:, t + 1:])
    with torch.no_grad():
        a, b = lam.fdm(s, z), lam.fdm(s2, z2)
    torch.testing.assert_close(a[:, : t + 1], b[:, : t + 1])
    assert not torch.allclose(a[:, t + 1:], b[:, t + 1:])


@pytest.mark.parametrize("fdm", [n for n in FDMS.names() if hasattr(FDMS.get(n).cls, "make_block")])
def test_backbone_fdm_starts_at_the_copy_baseline(tiny, fdm):
    d, lam = _model(tiny, f"fdm={fdm}")
    s, z = torch.randn(2, d.frames - 1, d.patches, d.state), torch.randn(2, d.frames - 1, d.latent)
    with torch.no_grad():
        assert torch.count_nonzero(lam.fdm(s, z)) == 0
        _, paper_init = _model(tiny, f"fdm={fdm}", "fdm.zero_out=false")
        assert torch.count_nonzero(paper_init.fdm(s, z)) > 0


@pytest.mark.parametrize("processor", PROCESSORS.names())
def test_processor_keeps_shape_and_is_causal(tiny, processor):
    d, lam = _model(tiny, f"processor={processor}")
    f = torch.randn(2, d.frames, d.patches, d.feat)
    f2 = f.clone()
    f2[:, 2:] += 1.0
    with torch.no_grad():
        a, b = lam.processor(f), lam.processor(f2)
    assert a.shape == f.shape
    torch.testing.assert_close(a[:, :2], b[:, :2])


@pytest.mark.parametrize("slot,name", [("adapter", n) for n in ADAPTERS.names()] +
                         [("decoder", n) for n in DECODERS.names()])
def test_adapter_and_decoder_keep_the_contract(tiny, slot, name):
    # states as wide as the features, so the identity adapter and decoder compose too
    d, lam = _model(tiny, f"{slot}={name}", "dims.state=${dims.feat}")
    f = lam.encode(_frames(lam))
    out = lam(f)
    assert out.s.shape == (2, d.frames, d.patches, d.state)
    assert out.f_hat.shape == (2, d.frames - 1, d.patches, d.feat)
    out.f_hat.pow(2).mean().backward()
    assert all(p.grad is not None for p in lam.idm.parameters()), f"{slot}={name} cuts the gradient to the IDM"


def test_identity_parts_need_states_as_wide_as_features(tiny):
    from registry import ConfigError

    for slot in ("adapter", "decoder"):
        with pytest.raises(ConfigError, match=f"{slot}=identity .*set dims.state="):
            build_lam(tiny(f"{slot}=identity"))


@pytest.mark.parametrize("bottleneck", BOTTLENECKS.names())
def test_bottleneck_wraps_any_idm(tiny, bottleneck):
    d, lam = _model(tiny, f"bottleneck={bottleneck}")
    z, aux = lam.bottleneck(torch.randn(2, d.frames - 1, d.latent))
    assert z.shape == (2, d.frames - 1, d.latent) and aux.ndim == 0 and torch.isfinite(aux)


@pytest.mark.parametrize("idm,bottleneck", list(itertools.product(IDMS.names(), BOTTLENECKS.names())))
def test_l_act_s_idm_pass_holds_the_idm_fixed(tiny, idm, bottleneck):
    """L_act's second IDM pass, on the predicted state, passes its gradient to that state (so to the FDM) and none to
    the IDM's or its bottleneck's weights: let in, the IDM is rewarded for ignoring the difference between true and
    predicted states (the collapse of issue 4). The learning test's old negative control patched this leak back in;
    this catches it on every IDM and bottleneck, in a second."""
    d, lam = _model(tiny, f"idm={idm}", f"bottleneck={bottleneck}")
    s_prev = torch.randn(2, d.frames - 1, d.patches, d.state)
    s_hat = torch.randn(2, d.frames - 1, d.patches, d.state, requires_grad=True)
    lam._infer_frozen(s_prev, s_hat).square().sum().backward()
    for name, p in [*lam.idm.named_parameters(), *lam.bottleneck.named_parameters()]:
        assert p.grad is None, f"L_act's IDM pass trains the IDM's {name}"
    assert s_hat.grad is not None and s_hat.grad.any(), "L_act's IDM pass passes no gradient to the predicted state"


def test_rollout_matches_teacher_forcing_on_first_step(tiny):
    _, lam = _model(tiny)
    f = lam.encode(_frames(lam))
    with torch.no_grad():
        out = lam(f)
        s_roll = lam.rollout(out.s[:, 0], out.z)
    torch.testing.assert_close(s_roll[:, 0], out.s_hat[:, 0])
    assert s_roll.shape == out.s_hat.shape


@pytest.mark.parametrize("fdm", FDMS.names())
def test_rollout_loss_trains_the_fdm_through_its_own_predictions(tiny, fdm):
    from components.losses import LossConfig, lam_loss

    _, lam = _model(tiny, f"fdm={fdm}")
    _random_head(lam)
    lam.freeze(["adapter", "idm", "decoder"])  # the utilization protocol: the FDM alone trains
    out = lam(lam.encode(_frames(lam)), rollout=True)
    with torch.no_grad():
        torch.testing.assert_close(out.s_roll, lam.rollout(out.s[:, 0], out.z))
    only_rollout = LossConfig(lambda_r=0, lambda_g=0, lambda_a=0, lambda_s=0, lambda_v=0, lambda_rollout=1.0)
    loss, terms = lam_loss(out, only_rollout)
    assert torch.isclose(loss, terms["rollout_loss"]) and loss > 0
    loss.backward()
    grads = [p.grad for p in lam.fdm.parameters() if p.requires_grad]
    assert grads and all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)
    assert lam_loss(lam(lam.encode(_frames(lam))), only_rollout)[1]["rollout_loss"] == 0  # off: not computed


def test_at_fdm_gate_starts_at_sigmoid_minus_one(tiny):
    _, lam = _model(tiny, "fdm=at")
    gates = [m for n, m in lam.fdm.named_parameters() if n.endswith("gate")]
    assert gates, "AT-FDM exposes one learned gate per block"
    for g in gates:
        torch.testing.assert_close(torch.sigmoid(g), torch.sigmoid(torch.full_like(g, -1.0)))


def test_aq_attention_maps_are_distributions_over_patches(tiny):
    d, lam = _model(tiny, "idm=aq")
    s = torch.randn(2, d.frames, d.patches, d.state)
    with torch.no_grad():
        attn = lam.idm.attention(s[:, :-1], s[:, 1:])
    assert attn.shape[:2] == (2, d.frames - 1) and attn.shape[-1] == d.patches
    torch.testing.assert_close(attn.sum(-1), torch.ones(attn.shape[:-1]))


def test_aq_depthwise_conv_as_2d_time_taps_equals_the_3d_conv():
    from components.idm.aq import ConvBlock

    torch.manual_seed(0)
    for kernel in (1, 3, 5):
        block = ConvBlock(6, kernel, 2.0)
        x = torch.randn(2, 5, 4, 4, 6, requires_grad=True)
        fast = block.depthwise(x)
        slow = block.conv(x.permute(0, 4, 1, 2, 3)).permute(0, 2, 3, 4, 1)
        torch.testing.assert_close(fast, slow)
        grads = [torch.autograd.grad(y.square().sum(), [x, block.conv.weight, block.conv.bias]) for y in (fast, slow)]
        for g_fast, g_slow in zip(*grads):
            torch.testing.assert_close(g_fast, g_slow, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("x_shape, context_shape, kwargs", [
    ((2, 5, 7, 12), (2, 1, 9, 10), {}),  # one context shared over T (the decoder's first frame): folded
    ((2, 5, 7, 12), (1, 1, 9, 10), {}),
    ((2, 5, 7, 12), (2, 5, 9, 10), {}),
    ((2, 5, 7, 12), (9, 10), {}),
    ((4, 7, 12), (4, 9, 10), {}),
    ((2, 5, 7, 12), None, {"causal": True}),
    ((2, 5, 7, 12), None, {"mask": torch.eye(7, dtype=torch.bool) | torch.rand(7, 7).gt(0.5)}),
])
def test_attention_equals_sdpa_on_explicitly_broadcast_keys(x_shape, context_shape, kwargs):
    """Attention flattens leading dims (and folds a shared context into the query length) for SDPA's fused kernel;
    the numbers must be those of one plain SDPA call on the keys broadcast to every query."""
    from components.layers import Attention

    torch.manual_seed(0)
    attn = Attention(12, 3, 4, context_dim=10 if context_shape else None)
    x = torch.randn(*x_shape)
    context = torch.randn(*context_shape) if context_shape else None
    q, k, v = attn.project(x, x if context is None else context)
    k, v = k.expand(*q.shape[:-2], *k.shape[-2:]), v.expand(*q.shape[:-2], *v.shape[-2:])
    y = torch.nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=kwargs.get("mask"),
                                                         is_causal=kwargs.get("causal", False))
    torch.testing.assert_close(attn(x, context, **kwargs), attn.out(y.transpose(-2, -3).flatten(-2)))


def test_covariance_term_is_zero_for_independent_dims_and_grows_with_repeated_ones():
    from components.losses import covariance

    torch.manual_seed(0)
    independent = torch.randn(64, 16, 8)
    repeated = independent[..., :1].expand(-1, -1, 8)
    assert covariance(independent) < 0.05 and covariance(repeated) > 0.5
