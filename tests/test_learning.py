"""A regression test for learning (docs/learning.md): a trained act_lam's latent must carry the action.

The tiny scale with enough data to learn from: 64 px frames on an 8x8 patch grid, 120 episodes, a fixed seed and
step count. The study measured probe R² 0.68 (seed 0) and 0.76 (seed 1) against a random IDM's -0.03 and -0.09
(gaps 0.71 and 0.85); the margin asserted is 0.55. The negative control evaluates the same trained run with its IDM
shown another window's motion: seed 0's gap falls to 0.11 (-0.10 against -0.21). The leak of L_act's gradient into
the IDM, which an earlier control patched in and trained a second run for (gap 0.48 on seed 0, above the margin on
seeds 1 and 2), is caught directly by tests/test_components.py on every IDM.
"""
import pytest

from zoo.config import load_config
from zoo.train import train

LEARNS = ["data.image_size=64", "dims.grid=8", "dims.frames=8", "data.episodes=120", "data.split=[0.6,0.1,0.3]",
          "data.windows.train=1000", "data.windows.val=50", "data.windows.test=500", "eval.windows=500",
          "bottleneck=norm", "train.batch_size=16", "train.lr=1e-3", "train.steps=1500", "train.val_every=500",
          "train.ckpt_every=1500", "eval.metrics=[probe]", "seed=0"]
MARGIN = 0.55
# 1500 fixed steps: ~2.5 min on a free core, 563-600 s in CI beside the other worker's Ray sweeps (stop 52 timed out
# at the suite's 600 s). The work cannot shrink without re-measuring the margin, so the limit is the test's own.
LEARNING_TIMEOUT_S = 1500


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One training run's final metrics, twice: as trained, and with its IDM shown the wrong motion, on the same
    weights and windows. Each window's next states are those of the window 16 away in the evaluation's chunks of 32
    (another episode: the held-out windows are sorted by episode, 9 an episode here), for the model and its
    random-IDM reference alike: z still moves with the frames, but not with this window's action."""
    from components.lam import LAM
    from zoo import train as training

    blinded = {}
    evaluate = training.final_metrics

    def and_blinded(lam, *args):
        values = evaluate(lam, *args)
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(LAM, "latents", lambda self, s: self.infer(s[:, :-1], s[:, 1:].roll(len(s) // 2, 0))[0])
            blinded.update(evaluate(lam, *args))
        return values

    cfg = load_config(["scale=tiny", *LEARNS, f"train.run_dir={tmp_path_factory.mktemp('learning') / 'run'}"])
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(training, "final_metrics", and_blinded)
        return train(cfg, progress=False).metrics, blinded


def gap(m: dict) -> float:
    return m["probe/r2"] - m["probe/r2_random_idm"]


@pytest.mark.slow
@pytest.mark.timeout(LEARNING_TIMEOUT_S)
def test_trained_act_lam_probes_far_above_a_random_idm(trained):
    m, _ = trained
    assert gap(m) > MARGIN, m


@pytest.mark.slow
@pytest.mark.timeout(LEARNING_TIMEOUT_S)
def test_the_learning_test_fails_when_the_idm_sees_another_window_s_motion(trained):
    _, blind = trained
    assert gap(blind) < MARGIN, blind
