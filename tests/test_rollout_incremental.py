"""Incremental rollouts (`fdm.step`, `LAM.rollout`) equal the full recomputation; the util and rollout families share
one rollout per latent per window and report what they reported before (issue 26). Iterated over every FDM config,
so a new FDM is tested by adding its YAML (tests/test_components.py requires one)."""
import pytest
import torch

from zoo.bench.evaluation import families_before, reference_rollout
from zoo.config import build_lam, groups
from zoo.metrics import evaluate
from zoo.metrics.family import EvalInputs

FDM_CONFIGS = groups("fdm")
HORIZON = 7  # longer than the tiny windows: the FDMs accept any history up to fdm.max_frames


def _model(tiny, *overrides):
    """A tiny LAM whose FDM weights are all perturbed: zero-initialised heads, gates and FiLMs would hide paths."""
    torch.manual_seed(0)
    lam = build_lam(tiny(*overrides))
    with torch.no_grad():
        for p in lam.fdm.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return lam


def _inputs(lam, n=3, horizon=HORIZON, seed=1):
    gen = torch.Generator().manual_seed(seed)
    d = lam.dims
    return torch.randn(n, d.patches, d.state, generator=gen), torch.randn(n, horizon, d.latent, generator=gen)


@pytest.mark.parametrize("mode", ["eval", "train"])
@pytest.mark.parametrize("fdm", FDM_CONFIGS)
def test_incremental_rollout_equals_full_recomputation(tiny, fdm, mode):
    lam = _model(tiny, f"fdm={fdm}").train(mode == "train")  # no FDM has dropout; seeded alike all the same
    s0, z = _inputs(lam)
    with torch.no_grad():
        for h in range(1, HORIZON + 1):
            torch.manual_seed(2)
            fast = lam.rollout(s0, z[:, :h])
            torch.manual_seed(2)
            full = reference_rollout(lam, s0, z[:, :h])
            assert fast.shape == full.shape == (len(s0), h, *s0.shape[1:])
            torch.testing.assert_close(fast, full, atol=1e-5, rtol=1e-5, msg=lambda m, h=h: f"{fdm}, h={h}: {m}")
    assert not torch.allclose(full[:, -1], s0, atol=1e-3), "the rollout moved nothing: the test would be vacuous"


@pytest.mark.parametrize("fdm", FDM_CONFIGS)
def test_step_equals_teacher_forced_forward(tiny, fdm):
    """fdm.step on the true states of frames 0..t gives forward's prediction for frame t."""
    lam = _model(tiny, f"fdm={fdm}").eval()
    gen = torch.Generator().manual_seed(3)
    d = lam.dims
    s, z = torch.randn(2, HORIZON, d.patches, d.state, generator=gen), torch.randn(2, HORIZON, d.latent, generator=gen)
    with torch.no_grad():
        full, cache = lam.fdm(s, z), None
        for t in range(HORIZON):
            ds_hat, cache = lam.fdm.step(s[:, t], z[:, t], cache)
            torch.testing.assert_close(ds_hat, full[:, t], atol=1e-5, rtol=1e-5)


def test_step_past_the_temporal_position_table_is_an_error(tiny):
    lam = _model(tiny, "fdm=at", "fdm.max_frames=3")
    s0, z = _inputs(lam, horizon=4)
    with torch.no_grad():
        lam.rollout(s0, z[:, :3])
        with pytest.raises(ValueError, match="exceed the temporal position table"):
            lam.rollout(s0, z)


def test_cached_attention_equals_causal_attention_for_any_split():
    from components.layers import Attention, KVCache

    torch.manual_seed(0)
    attn, x = Attention(12, 3, 4), torch.randn(5, 6, 12)
    full, cache, parts = attn(x, causal=True), KVCache(), []
    for piece in x.split([2, 1, 3], dim=1):  # several new tokens at once take a causal mask offset by the cache
        parts.append(attn.forward_cached(piece, cache))
    torch.testing.assert_close(torch.cat(parts, 1), full, atol=1e-6, rtol=1e-6)
    assert cache.k.shape == (5, 3, 6, 4)


# ---------------------------------------------------------------- the families share one rollout per z per window


def _data(lam, n=11, seed=0):
    gen = torch.Generator().manual_seed(seed)
    d = lam.dims
    return torch.randn(n, d.frames, d.patches, d.feat, generator=gen)


@pytest.mark.parametrize("fdm", ["at", "conv"])
def test_families_report_what_they_did_before(tiny, fdm):
    """Before: the reference (full recomputation) rollout, three rollouts per window; after: `evaluate`."""
    lam = _model(tiny, f"fdm={fdm}").eval()
    feats_train, feats = _data(lam, 8, seed=1), _data(lam)
    horizons = list(range(1, lam.dims.frames))
    before = families_before(EvalInputs(lam, feats, feats_train, chunk=5, device="cpu"), horizons)
    for order in (["util", "rollout"], ["rollout", "util"]):
        after, _, _ = evaluate(EvalInputs(lam, feats, feats_train, chunk=5), order,
                               {"util": {"horizons": horizons}, "rollout": {"horizons": horizons}})
        assert set(after) == set(before)
        for key, value in before.items():  # U is a percentage of a small difference: compared absolutely, / 100
            tol = {"abs": 1e-4} if key.startswith("util/U@") else {"rel": 1e-6, "abs": 1e-12}
            assert after[key] == pytest.approx(value, **tol), key
    assert before["rollout/mse@3"] != before["rollout/mse@1"]  # the rollout is not trivially flat


def test_each_latent_is_rolled_out_once_per_window(tiny, monkeypatch):
    lam = _model(tiny).eval()
    feats_train, feats = _data(lam, 8, seed=1), _data(lam)
    rows = []
    rollout = lam.rollout
    monkeypatch.setattr(lam, "rollout", lambda s0, z: rows.append(len(s0)) or rollout(s0, z))
    evaluate(EvalInputs(lam, feats, feats_train, chunk=5), ["util", "rollout"])
    assert rows == [10, 10, 2]  # chunks of 5, 5 and 1 windows, inferred and mean latents in one batch each
    rows.clear()
    evaluate(EvalInputs(lam, feats, feats_train, chunk=5), ["rollout", "util"])
    assert sum(rows) == 2 * len(feats)  # rollout first: the inferred z, then util adds only the mean z
    rows.clear()
    evaluate(EvalInputs(lam, feats, feats_train, chunk=5), ["rollout"])
    assert sum(rows) == len(feats)


# ---------------------------------------------------------------- the benchmark (structure, never timings)


def test_eval_bench_runs_every_fdm_at_the_tiny_scale(tmp_path, capsys):
    from zoo.bench import main

    out = tmp_path / "BENCHMARKS.md"
    assert main(["eval", "--scale", "tiny", "--windows", "3", "--rounds", "1", "--out", str(out)]) == 0
    text = out.read_text()
    assert "## Evaluation: incremental, shared rollouts (issue 26), scale=tiny" in text
    table = [line for line in text.splitlines() if line.startswith("| ")]
    assert [line.split(" | ")[0][2:] for line in table[1:]] == FDM_CONFIGS
    assert all(line.count("|") == 10 for line in table) and "speedup >= 5x" in text
    assert main(["eval", "--fdms", "att", "--no-write"]) == 2
    assert "att" in capsys.readouterr().err
