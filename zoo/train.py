"""`zoo train`: teacher forcing on cached features, checkpoints, validation, final metrics, MLflow.

    zoo train preset=act_lam scale=cpu loss.lambda_v=0
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from components.lam import LAM
from components.losses import LossConfig, lam_loss
from registry import ConfigError
from zoo import cache_dir, checkpoint
from zoo.config import RunConfig, TrainConfig, build_lam, run_name
from zoo.cores import CoreShare
from zoo.data.feature_data import FeatureData
from zoo.devices import pick_device, seed_everything
from zoo.evaluate import final_metrics
from zoo.optim import AdamW
from zoo.store.runs import run_reference
from zoo.store.tags import Tag
from zoo.store.tracker import NullTracker, Tracker
from zoo.store.uri import store_id
from zoo.system_metrics import SystemSampler

log = logging.getLogger("zoo.train")
VAL_KEYS = ("rec_loss", "grid_loss", "action_loss")
VAL_PROBE = "val/probe_r2"  # logged at each validation when the val windows have actions


class TrainingDiverged(RuntimeError):
    """The loss became NaN or inf; the last good checkpoint is kept."""


@dataclass
class RunResult:
    run_id: str | None
    run_dir: Path
    step: int
    metrics: dict[str, float] = field(default_factory=dict)
    note: str | None = None  # one line when a cached run dir was not resumed (it belonged to another run)


def run_key(run: RunConfig) -> str:
    """Identifies a training run: the config without what may change across a resume (steps, threads, eval,
    tracking)."""
    c = OmegaConf.to_container(run.yaml, resolve=True)
    # A decaying schedule's every step depends on the length, so only a constant one resumes into more steps; a
    # constant one is also what every run had before train.schedule existed, so their keys (and caches) stay valid.
    constant = ("steps", "schedule") if c["train"].get("schedule", "constant") == "constant" else ()
    for key in (*constant, "run_dir", "threads"):
        c["train"].pop(key, None)
    for key in ("eval", "tracking"):
        c.pop(key, None)
    return hashlib.sha256(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:12]


def learning_rate(t: TrainConfig, step: int) -> float:
    """train.lr at a step: constant (the paper's), or cosine from train.lr at step 0 to 0 at train.steps."""
    if t.schedule == "cosine":
        return t.lr * 0.5 * (1 + math.cos(math.pi * step / t.steps))
    return t.lr


def _terminal(stream) -> bool:
    """Whether a stream is a terminal; Tune's per-trial log files wrap stdout/stderr in objects without isatty."""
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def _prepare(run: RunConfig, device: torch.device) -> tuple[LAM, AdamW]:
    t = run.train
    lam = build_lam(run)
    if t.init_from:
        source = t.init_from
        if run_reference(source):  # runs:/<id>: that run's checkpoint, from this machine or the store
            from zoo.checkpoint import fetch_checkpoint

            source = fetch_checkpoint(run_reference(source), run.tracking.uri)
        checkpoint.init_parts(lam, source, t.init_parts)
    lam.freeze(t.freeze)  # its parts were checked by TrainConfig
    lam.to(device)
    params = [p for p in lam.parameters() if p.requires_grad]
    if not params:
        raise ConfigError("train.freeze leaves nothing to train: unfreeze at least one part")
    opt = AdamW(params, lr=t.lr, betas=tuple(t.betas), weight_decay=t.weight_decay)
    return lam, opt


@torch.no_grad()
def validate(lam: LAM, data: FeatureData, t: TrainConfig, loss_cfg: LossConfig, device: torch.device) -> dict[str, float]:
    """The losses on the fixed val windows, and `val/probe_r2`: a ridge probe of their latents on the true actions
    (split by episode; seconds), an action metric a search or scheduler can rank trials by as they train."""
    lam.eval()
    n = min(data.size("val"), t.val_windows)
    sums = dict.fromkeys(VAL_KEYS, 0.0)
    latents = []
    for start in range(0, n, t.batch_size):
        idx = np.arange(start, min(start + t.batch_size, n))
        out = lam(data.batch("val", idx).to(device))
        _, terms = lam_loss(out, loss_cfg)
        latents.append(out.z.cpu())
        for k in VAL_KEYS:
            sums[k] += float(terms[k]) * len(idx)
    lam.train()
    values = {f"val/{k}": v / max(n, 1) for k, v in sums.items()}
    val = data.splits.val
    if n and val.actions is not None and len(np.unique(val.episode[:n])) >= 2:
        from zoo.metrics.probe import linear_probe

        z = torch.cat(latents)  # (n,T',dz)
        episodes = np.repeat(val.episode[:n], z.shape[1])
        values[VAL_PROBE] = linear_probe(z.flatten(0, 1), val.actions[:n].reshape(-1, val.actions.shape[-1]),
                                         seeds=(0,), groups=episodes)["probe/r2"]
    return values


def train(run: RunConfig, tracker: Tracker | None = None, resume: bool | Path = False,
          progress: bool = True) -> RunResult:
    """Train one model; `tracker` (zoo.store.tracker.MlflowTracker, a sweep's reporter; none: NullTracker) receives
    everything logged. `resume`: True continues from the run directory's last checkpoint, a path from that one."""
    tracker = tracker if tracker is not None else NullTracker()
    t = run.train
    share = None if t.threads else CoreShare()  # 0: this process's share of the cores, among the trainers running
    torch.set_num_threads(int(t.threads) or share.threads())
    device = pick_device(run.device)
    store = getattr(tracker, "uri", None)  # one run dir per config and store: stores never share a cache
    run_dir = Path(t.run_dir) if t.run_dir else cache_dir("runs", run_key(run) + (f"-{store_id(store)}" if store else ""))
    seed_everything(run.seed)
    lam, opt = _prepare(run, device)
    data = FeatureData(run.data, run.dims.frames, run.seed, lam.encoder)
    held = checkpoint.lock(run_dir)  # one process per run dir, or their checkpoints overwrite each other
    try:
        return _train(_Session(run, tracker, device, run_dir, lam, opt, data, share), resume, progress)
    finally:
        held.release()
        if share is not None:
            share.release()


@dataclass
class _Session:
    """What one training run is made of, built by `train`."""

    run: RunConfig
    tracker: Tracker
    device: torch.device
    run_dir: Path
    lam: LAM
    opt: AdamW
    data: FeatureData
    share: CoreShare | None

    @property
    def t(self) -> TrainConfig:
        return self.run.train

    @property
    def loss(self) -> LossConfig:
        return self.run.loss


def _train(s: _Session, resume: bool | Path, progress: bool) -> RunResult:
    run_id, last, note = _open_run(s, resume)
    step = 0
    if last is not None:
        step = checkpoint.load(last, s.lam, s.opt)["step"]
        log.info("resuming %s from step %d", s.run_dir, step)
    if last is not None and step >= s.t.steps:
        s.tracker.checkpointed(last, step)  # finished before it was logged: its artifact still goes to the run

    system = SystemSampler(s.run.tracking.system_metrics)
    autocast = torch.autocast("cuda", dtype=torch.bfloat16, enabled=bool(s.t.bf16) and s.device.type == "cuda")
    if s.t.compile:  # compiled graphs in the project's cache, so the next trial and run load them (BENCHMARKS.md)
        os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(cache_dir("inductor")))
    forward = torch.compile(s.lam) if s.t.compile else s.lam  # shares lam's weights; checkpoints still save lam
    bar = tqdm(total=s.t.steps, initial=step, disable=not progress, dynamic_ncols=True, file=sys.stderr, desc="train",
               mininterval=0.5 if _terminal(sys.stderr) else 30)  # a log file gets a line every 30 s
    s.lam.train()
    try:
        while step < s.t.steps:
            loss_value, terms, grad_norm = _step(s, forward, autocast, step)
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{loss_value:.4f}", rec=f"{float(terms['rec_loss'].detach()):.4f}", refresh=False)
            _after_step(s, step, run_id, (loss_value, terms, grad_norm), system)
        bar.close()
        metrics = final_metrics(s.lam, s.data, s.run, s.device, s.tracker)
    except TrainingDiverged as err:
        bar.close()
        s.tracker.finish("FAILED", str(err))
        raise
    except BaseException as err:
        bar.close()
        interrupted = isinstance(err, KeyboardInterrupt)  # the run is marked, the checkpoints stay for --resume
        s.tracker.finish("KILLED" if interrupted else "FAILED",
                         f"interrupted at step {step}" if interrupted else f"{type(err).__name__}: {err}")
        raise
    s.tracker.finish("FINISHED")
    return RunResult(run_id, s.run_dir, step, metrics, note)


def _open_run(s: _Session, resume: bool | Path) -> tuple[str | None, Path | None, str | None]:
    """The run this training logs to, new or resumed, and the checkpoint it resumes from: -> (run id, checkpoint or
    None, a note when the run dir's checkpoints belonged to another run and it trains afresh)."""
    last = checkpoint.resolve(resume) if isinstance(resume, Path) else checkpoint.latest(s.run_dir) if resume else None
    # The run these checkpoints belong to: the checkpoint's record, else the run dir's (killed before the first one).
    previous = (last and checkpoint.read_state(last).get("run_id")) or (
        checkpoint.owner(s.run_dir)["run_id"] if resume is True else None)
    note = None
    run_id = s.tracker.start(s.run, run_name(s.run), previous)
    if resume is True and previous and run_id != previous:
        # The store is the record and a run dir only its cache: this one caches a run the store does not hold
        # (the store was deleted or is another one, or the run is another sweep's), so it is not resumed.
        note = (f"{s.run_dir} caches run {previous} of {checkpoint.owner(s.run_dir)['store'] or 'another store'}, "
                f"not this store's run {run_id}: training afresh")
        log.warning(note)
        last = None
    if last is None:
        checkpoint.clear(s.run_dir)  # a fresh run: older checkpoints here (newer by step) must not shadow its own
    if run_id:
        checkpoint.set_owner(s.run_dir, run_id, getattr(s.tracker, "uri", None))  # now, so a kill resumes this run
    s.tracker.tag(Tag.RUN_DIR, str(s.run_dir))
    s.tracker.tag(Tag.DEVICE, str(s.device))  # what it trained on (a sweep's params hold what was asked)
    store = s.data.splits.store
    s.tracker.dataset(store.name, store.content_hash, str(store.path))
    return run_id, last, note


def _step(s: _Session, forward, autocast, step: int) -> tuple[float, dict, torch.Tensor]:
    """One optimizer step at `step`: -> (the loss, its terms, the gradient norm before clipping)."""
    # Batches and dropout are a function of (seed, step), so a resumed run repeats an uninterrupted one.
    rng = np.random.default_rng([s.run.seed, step])
    if s.share is not None and step % 25 == 0:
        torch.set_num_threads(s.share.threads())  # trainers started or ended beside this one
    torch.manual_seed(s.run.seed * 1_000_003 + step)
    size = s.data.size("train")
    idx = np.sort(rng.choice(size, size=min(s.t.batch_size, size), replace=False))
    with autocast:
        out = forward(s.data.batch("train", idx).to(s.device), consistency=s.loss.lambda_a > 0,
                      symmetry=s.loss.lambda_s > 0, reconstruct=s.loss.lambda_r > 0,
                      rollout=s.loss.lambda_rollout > 0)
        loss, terms = lam_loss(out, s.loss)
    loss_value = float(loss.detach())
    if not math.isfinite(loss_value):
        kept = checkpoint.latest(s.run_dir)
        raise TrainingDiverged(f"loss is {loss_value} at step {step}: lower train.lr or check the data; "
                               f"last good checkpoint: {kept or 'none yet'}")
    s.opt.zero_grad()
    loss.backward()
    grad_norm = torch.nn.utils.clip_grad_norm_(s.lam.parameters(), s.t.grad_clip)
    for group in s.opt.param_groups:  # a function of the step, so a resumed run keeps the schedule
        group["lr"] = learning_rate(s.t, step)
    s.opt.step()
    return loss_value, terms, grad_norm


def _after_step(s: _Session, step: int, run_id: str | None, stepped: tuple, system: SystemSampler) -> None:
    """What comes after `step` steps (`stepped`: what `_step` returned): the training metrics every 10th,
    validation and a checkpoint at theirs."""
    last = step == s.t.steps
    if step % 10 == 0 or last:
        loss_value, terms, grad_norm = stepped
        s.tracker.metrics({"train/loss": loss_value, "train/grad_norm": float(grad_norm),
                           "train/lr": s.opt.param_groups[0]["lr"],
                           **{f"train/{k}": float(v.detach()) for k, v in terms.items()}, **system.sample()}, step)
    if step % s.t.val_every == 0 or last:
        s.tracker.metrics(validate(s.lam, s.data, s.t, s.loss, s.device), step)
    if step % s.t.ckpt_every == 0 or last:
        saved = checkpoint.save(s.run_dir, s.lam, s.opt, step, {"run_id": run_id, "config": OmegaConf.to_container(s.run.yaml)})
        s.tracker.checkpointed(saved, step)
