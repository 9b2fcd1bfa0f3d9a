"""Does training learn actions? probe/mse of a trained model against the same model with a re-initialised IDM.

    .venv/bin/python benchmarks/probe_random_idm.py RUN_OR_CHECKPOINT_DIR
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from zoo import checkpoint
from zoo.config import build_lam
from zoo.metrics import evaluate
from zoo.train import FeatureData


def probe(lam, data, n) -> tuple[float, float]:
    test = data.splits.test
    values, _, _ = evaluate(lam, data.batch("train", np.arange(n)), data.batch("test", np.arange(n)),
                            torch.as_tensor(test.actions[:n]), None, metrics=["probe"])
    return values["probe/mse"], values["probe/mse_std"]


def main(path: str) -> int:
    ckpt = checkpoint.resolve(path)
    cfg = OmegaConf.create(checkpoint.read_state(ckpt)["config"])
    lam = build_lam(cfg)
    checkpoint.load(ckpt, lam)
    data = FeatureData(cfg, lam)
    n = min(len(data.splits.test), int(cfg.eval.windows))
    trained = probe(lam, data, n)
    torch.manual_seed(12345)
    fresh = build_lam(cfg)  # same architecture, new random weights; only its IDM is swapped in
    lam.idm.load_state_dict(fresh.idm.state_dict())
    random_idm = probe(lam, data, n)
    print(f"{cfg.preset} at scale={cfg.scale}, step {checkpoint.read_state(ckpt)['step']}, {n} test windows")
    print(f"  probe/mse trained IDM: {trained[0]:.4f} ± {trained[1]:.4f}")
    print(f"  probe/mse random IDM:  {random_idm[0]:.4f} ± {random_idm[1]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
