"""A regression test for learning (docs/learning.md): a trained act_lam's latent must carry the action.

The tiny scale with enough data to learn from: 64 px frames on an 8x8 patch grid, 120 episodes, a fixed seed and
step count. The study measured probe R² 0.68 (seed 0) and 0.76 (seed 1) against a random IDM's -0.03 and -0.09
(gaps 0.71 and 0.85). With L_act's gradient let into the IDM (the collapse of issue 4) the same run reached 0.46
against -0.03 (gap 0.48): standardised z cannot collapse to a constant, but the latent loses a third of what it
carries. The margin asserted (0.55) lies between the two. The negative control separates on seed 0 only: on seeds 1
and 2 the same patched run reaches gaps of 0.81 and 0.56 (docs/learning.md, "The regression test").
"""
import pytest

from zoo.train import train

LEARNS = ["data.image_size=64", "dims.grid=8", "dims.frames=8", "data.episodes=120", "data.split=[0.6,0.1,0.3]",
          "data.windows.train=1000", "data.windows.val=50", "data.windows.test=500", "eval.windows=500",
          "bottleneck=norm", "train.batch_size=16", "train.lr=1e-3", "train.steps=1500", "train.val_every=500",
          "train.ckpt_every=1500", "eval.metrics=[probe]", "seed=0"]
MARGIN = 0.55
# 1500 fixed steps: ~2.5 min on a free core, 563-600 s in CI beside the other worker's Ray sweeps (stop 52 timed out
# at the suite's 600 s). The work cannot shrink without re-measuring the margin, so the limit is the test's own.
LEARNING_TIMEOUT_S = 1500


def trained_probe(tiny, tmp_path):
    cfg = tiny(*LEARNS, f"train.run_dir={tmp_path / 'run'}")
    return train(cfg, progress=False).metrics


@pytest.mark.slow
@pytest.mark.timeout(LEARNING_TIMEOUT_S)
def test_trained_act_lam_probes_far_above_a_random_idm(tiny, tmp_path):
    m = trained_probe(tiny, tmp_path)
    assert m["probe/r2"] - m["probe/r2_random_idm"] > MARGIN, m


@pytest.mark.slow
@pytest.mark.timeout(LEARNING_TIMEOUT_S)
def test_the_learning_test_fails_when_l_act_reaches_the_idm(tiny, tmp_path, monkeypatch):
    from components.lam import LAM

    monkeypatch.setattr(LAM, "_infer_frozen", lambda self, s_prev, s_next: self.infer(s_prev, s_next)[0])
    m = trained_probe(tiny, tmp_path)
    assert m["probe/r2"] - m["probe/r2_random_idm"] < MARGIN, m
