"""Can an IDM read the action when it is told the action? A supervised check, outside any LAM (issue 24).

    python benchmarks/supervised_idm.py [--steps 300] [--variants pair difference ...] [--bottleneck norm]

Each variant is an IDM of the cpu scale on the raw encoder features of the clean shapes world (identity adapter,
states = features), trained with a linear head on its latent to regress the true action (standardised, MSE, AdamW at
the cpu recipe's lr 1e-3, batch 8 windows), then scored by the head's R² per action dimension on 200 test windows.
No FDM, no reconstruction: if an IDM cannot fit the action here, no LAM objective will make it carry one in the same
budget, and the cause is the component's input or fit, not the losses around it. Each variant is one MLflow run in
the experiment `supervised_idm` (`train_loss`, `test_r2_<dim>`), under one parent run.
"""
from __future__ import annotations

import argparse
import time

import mlflow
import numpy as np
import torch
from torch import nn

from zoo.config import build_lam, load_config
from zoo.data.feature_data import FeatureData
from zoo.store.uri import default_uri

VARIANTS = {  # name: (config overrides, LayerNorm on each patch's difference before the IDM)
    "mlp": (["idm=mlp"], False),
    "deepconv": (["idm=deepconv"], False),
    "aq": (["idm=aq"], False),
    "mformer_pair": (["idm=mformer", "idm.input=pair"], False),  # mformer.yaml defaults to the difference
    "mformer_difference": (["idm=mformer", "idm.input=difference"], False),
    "mformer_difference+norm": (["idm=mformer", "idm.input=difference"], True),
}


def fit(variant: str, steps: int, bottleneck: str, seed: int = 0) -> dict[str, float]:
    overrides, norm_difference = VARIANTS[variant]
    cfg = load_config(["preset=act_lam", "scale=cpu", "data=shapes", "adapter=identity", "decoder=identity",
                       f"bottleneck={bottleneck}", "dims.state=${dims.feat}", *overrides])
    torch.manual_seed(seed)
    lam = build_lam(cfg)
    data = FeatureData(cfg.data, cfg.dims.frames, seed, lam.encoder)
    actions = {split: torch.as_tensor(np.asarray(getattr(data.splits, split).actions), dtype=torch.float32)
               for split in ("train", "test")}
    mean, std = actions["train"].flatten(0, 1).mean(0), actions["train"].flatten(0, 1).std(0) + 1e-6
    head = nn.Linear(cfg.dims.latent, actions["train"].shape[-1])
    difference_norm = nn.LayerNorm(cfg.dims.feat) if norm_difference else nn.Identity()
    params = [*lam.idm.parameters(), *lam.bottleneck.parameters(), *head.parameters(), *difference_norm.parameters()]
    opt = torch.optim.AdamW(params, lr=1e-3, weight_decay=0.0)

    def predict(f: torch.Tensor) -> torch.Tensor:
        s_prev, s_next = f[:, :-1], f[:, 1:]
        if norm_difference:  # the IDM in difference mode sees norm(s_next - s_prev), as AQ-IDM's input_norm
            s_next = s_prev + difference_norm(s_next - s_prev)
        return head(lam.infer(s_prev, s_next)[0])

    rng = np.random.default_rng(seed)
    lam.train()
    for _ in range(steps):
        idx = np.sort(rng.choice(data.size("train"), int(cfg.train.batch_size), replace=False))
        loss = (predict(data.batch("train", idx)) - (actions["train"][idx] - mean) / std).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    lam.eval()
    with torch.no_grad():
        idx = data.spread("test", 200)
        f, target = data.batch("test", idx), (actions["test"][idx] - mean) / std
        pred = torch.cat([predict(f[i:i + 25]) for i in range(0, len(f), 25)])
        r2 = 1 - (pred - target).pow(2).sum((0, 1)) / (target - target.mean((0, 1))).pow(2).sum((0, 1))
    return {"train_loss": loss.item(), **{f"test_r2_{i}": v for i, v in enumerate(r2.tolist())}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--bottleneck", default="norm", help="the cpu scale's (norm) or none")
    args = parser.parse_args()
    torch.set_num_threads(1)
    mlflow.set_tracking_uri(default_uri())
    mlflow.set_experiment("supervised_idm")
    print("| variant | steps | bottleneck | train loss (1 = predicting the mean) | test R² per action dim | s |")
    print("|---|---|---|---|---|---|")
    with mlflow.start_run(run_name=f"supervised_idm {args.steps} steps"):
        for variant in args.variants:
            start = time.time()
            with mlflow.start_run(run_name=variant, nested=True):
                mlflow.log_params({"variant": variant, "steps": args.steps, "bottleneck": args.bottleneck})
                values = fit(variant, args.steps, args.bottleneck)
                mlflow.log_metrics(values)
            r2 = ", ".join(f"{v:.3f}" for k, v in values.items() if k.startswith("test_r2"))
            print(f"| {variant} | {args.steps} | {args.bottleneck} | {values['train_loss']:.3f} | {r2} | "
                  f"{time.time() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
