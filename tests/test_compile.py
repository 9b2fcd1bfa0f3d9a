"""train.compile=true trains the same model as eager: every logged loss and a trial's final metrics agree within
float32 reordering (inductor fuses and reorders sums), not bit for bit."""
import math

import pytest

from zoo.store.tracker import NullTracker
from zoo.train import train

# Relative tolerance on every logged number: the compiled kernels' reordered
# float32 sums differ by ~1e-6 a step, and a few AdamW steps (lr 1e-3) keep that far below 1e-3.
RTOL, ATOL = 1e-3, 1e-5


class Recorder(NullTracker):
    def __init__(self):
        self.logged = {}

    def metrics(self, values, step):
        self.logged.update({(k, step): v for k, v in values.items() if not k.startswith("system/")})


# The FDM trial's training (frozen adapter, IDM and decoder; loss=state with its rollout term). The pretrain's
# (loss=paper, every part) compiled past the 600 s test timeout on 2 busy cores, so it is not here yet.
@pytest.mark.slow  # compiling takes minutes on 2 shared cores, even at the tiny scale (370 s measured under load)
@pytest.mark.parametrize("loss, extra", [("state", ["train.freeze=[adapter,idm,decoder]"])])
def test_compiled_training_matches_eager(tiny, tmp_path, monkeypatch, loss, extra):
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path / "inductor"))
    runs = {}
    for compile in (False, True):
        cfg = tiny(f"loss={loss}", *extra, "train.steps=4", "train.val_every=2", "train.ckpt_every=4",
                   "eval.metrics=[util,rollout]", f"train.compile={str(compile).lower()}",
                   f"train.run_dir={tmp_path / str(compile)}")
        recorder = Recorder()
        result = train(cfg, recorder, progress=False)
        runs[compile] = (recorder.logged, result.metrics)
    (eager, eager_final), (compiled, compiled_final) = runs[False], runs[True]
    assert eager.keys() == compiled.keys() and eager_final.keys() == compiled_final.keys()
    for key, value in {**eager, **eager_final}.items():
        other = {**compiled, **compiled_final}[key]
        if key in ("train/lr",) or not math.isfinite(value):
            continue
        assert other == pytest.approx(value, rel=RTOL, abs=ATOL), key
