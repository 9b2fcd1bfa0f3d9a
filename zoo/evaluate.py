"""`zoo eval RUN_ID_OR_CHECKPOINT [--metrics ...]`: the paper's metrics on a trained model, logged to its run."""
from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import OmegaConf

from registry import ConfigError
from zoo import checkpoint
from zoo.config import build_lam
from zoo.tracking import MlflowTracker, fetch_checkpoint, run_reference


def locate(target: str, tracker: MlflowTracker) -> tuple[Path, str | None]:
    """A checkpoint or run directory on disk, or a run (`runs:/<id>` or a bare id): its run dir when this machine
    has it, else its checkpoint artifact, downloaded."""
    path = Path(target).expanduser()
    if path.exists():
        found = checkpoint.resolve(path)
        return found, checkpoint.read_state(found).get("run_id")
    run_id = run_reference(target)
    if run_id is None:
        raise ConfigError(f"'{target}' is neither a checkpoint path nor a run (runs:/<id> or a 32-hex id)")
    return fetch_checkpoint(run_id, tracker.uri), run_id


def load_trained(target: str, tracker: MlflowTracker, verb: str):
    """A trained LAM on its device, logging into its own run (or a new `<verb> <checkpoint>` run when it has none).
    Returns (lam, cfg, checkpoint state, checkpoint path, run id or None, device)."""
    from zoo.train import pick_device

    path, run_id = locate(target, tracker)
    state = checkpoint.read_state(path)
    cfg = OmegaConf.create(state["config"])
    device = pick_device(cfg.device)
    lam = build_lam(cfg)
    checkpoint.load(path, lam)
    # Frozen as in training: a frozen weight takes other kernels (matmul folds when no operand requires grad), so
    # re-evaluating it unfrozen moved the probe by 1e-5; and `eff` counts the frozen parameters
    lam.freeze(OmegaConf.select(cfg, "train.freeze", default=None) or [])
    lam.to(device)
    if run_id:
        tracker.attach(run_id)
    else:
        tracker.start(cfg, f"{verb} {path.parent.name}/{path.name}")
    return lam, cfg, state, path, run_id, device


def main(target: str, metrics: list[str] | None, tracking_uri: str | None) -> int:
    from zoo.data.feature_data import FeatureData
    from zoo.metrics import family_config
    from zoo.train import final_metrics

    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    for name in metrics or ():
        family_config(name)  # an unknown family: did-you-mean, before the model loads
    tracker = MlflowTracker(tracking_uri)
    lam, cfg, _, path, run_id, device = load_trained(target, tracker, "eval")
    if metrics:
        cfg.eval.metrics = list(metrics)
    values = final_metrics(lam, FeatureData(cfg.data, cfg.dims.frames, cfg.seed, lam.encoder), cfg, device, tracker)
    if not run_id:
        tracker.finish("FINISHED")
    print(f"evaluated {path} -> run {tracker.run_id}")
    for key in sorted(values):
        print(f"  {key:<28} {values[key]:.5g}")
    return 0
