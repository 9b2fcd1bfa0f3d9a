"""`zoo sweep --dry-run`'s time estimate: step costs measured on this machine, then the sweep's schedule.

Calibration, per model kind (the LAM's parts and widths, what is frozen, which loss terms train): a few training
steps, a few validation forwards and the trial's evaluation families on random windows at two sizes (fixed cost +
cost per window), all at one torch thread, as a trial runs. Each is timed in the thread's CPU seconds, not wall
seconds: at one thread that is the wall time with the cores free, and on a shared machine it leaves out the time
other processes held the core. Cached under .cache/estimate/<machine>.json, one entry per kind and scale, so a
second dry run measures nothing. Random inputs cost what real ones do (no step depends on the values) except
planning, which needs the world: it is left out and said so.

A VM's speed moves with its host: this 2-core VM's 1-thread matmul ran at 34 GFLOP/s on one day and 81-94 two days
later, and a cached calibration read the slow day's main job 2x low. So each calibration records the matmul rate it
was made at, every estimate measures it again (half a second), and a rate more than 20 % away rescales the cached
costs by the ratio (within 20 % is the reference's own jitter on a busy machine, about 10 %).

A trial = steps x step + validations + evaluation + a fixed per-trial cost (Ray worker, data, MLflow, checkpoints);
the trials are packed into `concurrency` slots in grid order, slowed when more run than there are cores; the
pretrain stage (unless cached in the store) runs first. The sweep logs the estimate on its parent run
(`sweep/estimate_min` beside `sweep/wall_min`), so each run checks it.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import re
import statistics
import time
from pathlib import Path

from zoo import cache_dir
from zoo.atomic import atomic_write
from zoo.store.uri import resolve_uri

PER_TRIAL_S = 5.0    # a trial's process-side cost outside training and evaluation (BENCHMARKS.md: ~1-5 s)
PER_SWEEP_S = 20.0   # Ray start and stop, the store, the table (BENCHMARKS.md: 11-18 s, more on a fresh store)
UNCALIBRATED = ("planning",)  # needs the real world's episodes; not timed on random windows
ESTIMATE_METRIC = "sweep/estimate_min"  # on the parent run, beside sweep/session_min (zoo.store.runs)
CALIBRATION = 5      # the version of what is measured: a new one invalidates the cache
SPEED_BAND = 0.2     # a matmul rate within 20 % of the calibration's is the same machine speed (jitter ~10 %)
RATE_METRIC = "sweep/matmul_gflops"  # the machine's speed when the sweep started, beside its estimate


def enabled() -> bool:
    """ZOO_ESTIMATE=0 turns the calibration off (the test suite does: its dry runs would each calibrate)."""
    return os.environ.get("ZOO_ESTIMATE", "1") != "0"


def machine_key() -> str:
    """CPU model and core count: calibrations are reused on the same machine only."""
    cpu = platform.machine()
    try:
        names = re.findall(r"^model name\s*:\s*(.+)$", Path("/proc/cpuinfo").read_text(), re.MULTILINE)
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return re.sub(r"[^A-Za-z0-9]+", "-", f"{cpu}-{os.cpu_count()}cores").strip("-").lower()


def kind_key(run, frozen: list[str]) -> str:
    """What a calibration measured: the model, the step's shape and terms, the evaluation (a RunConfig's)."""
    from omegaconf import OmegaConf

    c = OmegaConf.to_container(run.yaml, resolve=True)
    loss = run.loss
    kind = {k: c.get(k) for k in ("idm", "fdm", "processor", "decoder", "bottleneck", "adapter", "dims", "encoder")}
    kind.update(frozen=sorted(frozen), batch=c["train"]["batch_size"], val_windows=c["train"]["val_windows"],
                compile=c["train"].get("compile"), metrics=sorted(c["eval"]["metrics"] or []),
                eval={m: c["eval"].get(m) for m in c["eval"]["metrics"] or []}, version=CALIBRATION,
                terms=[loss.lambda_a > 0, loss.lambda_s > 0, loss.lambda_r > 0, loss.lambda_rollout > 0])
    return hashlib.sha256(json.dumps(kind, sort_keys=True, default=str).encode()).hexdigest()[:12]


def matmul_rate(repeats: int = 15) -> float:
    """This core's 1-thread FP32 1024x1024 matmul rate now, GFLOP/s: the median in thread CPU seconds (~0.5 s)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        g = torch.Generator().manual_seed(0)
        a, b = torch.randn(1024, 1024, generator=g), torch.randn(1024, 1024, generator=g)
        a @ b  # first-call allocations
        return 2 * 1024**3 / statistics.median(_seconds(lambda: a @ b) for _ in range(repeats)) / 1e9
    finally:
        torch.set_num_threads(threads)


def speed_scale(calibrated_gflops: float, now_gflops: float) -> float:
    """What a cached cost is multiplied by: 1 within SPEED_BAND of the calibration's rate, else their ratio."""
    ratio = calibrated_gflops / now_gflops
    return 1.0 if abs(ratio - 1) <= SPEED_BAND else ratio


def calibrate(run, frozen: list[str], steps: int = 3) -> dict:
    """Seconds of one training step, one validation batch, and the evaluation's fixed and per-window cost."""
    import numpy as np
    import torch

    from components.losses import lam_loss
    from zoo.config import build_lam
    from zoo.metrics import EvalInputs, evaluate
    from zoo.metrics.efficiency import Clip, TrainStep

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as a trial at resources.cpu 1
    try:
        torch.manual_seed(0)
        lam = build_lam(run)
        lam.freeze(frozen)
        d, b = run.dims, run.train.batch_size
        shape = (b, d.frames, d.grid**2, d.feat)
        step = TrainStep(lam, Clip(frames=shape), device="cpu", loss_cfg=run.loss, lr=run.train.lr,
                         compile=run.train.compile)
        gflops = matmul_rate()
        step()  # first-call allocations (and, compiled, the compile: not a per-step cost)
        wall = time.perf_counter()
        cpu = time.thread_time()
        step_s = statistics.median(_seconds(step) for _ in range(steps))
        model, x = step.model, step.x
        model.eval()
        with torch.no_grad():
            lam_loss(model(x), run.loss)
            val_s = _seconds(lambda: lam_loss(model(x), run.loss))
        metrics = [m for m in run.eval.metrics if m not in UNCALIBRATED]
        eval_s = {}
        for n in (16, 48):
            g = torch.Generator().manual_seed(n)
            feats = torch.randn(n, d.frames, d.grid**2, d.feat, generator=g)
            actions = torch.rand(n, d.frames - 1, 2, generator=g) * 2 - 1
            labels = torch.randint(0, 4, (n, d.frames - 1), generator=g)
            inputs = EvalInputs(model, feats, feats, actions, labels_test=labels, episodes_test=np.arange(n) // 4,
                                device="cpu")
            start = time.thread_time()
            if metrics:
                evaluate(inputs, metrics, run.eval.families)
            eval_s[n] = time.thread_time() - start
        # how much of the wall time other processes held this core: informative only, the times above exclude it
        load = (time.perf_counter() - wall) / max(time.thread_time() - cpu, 1e-9)
        per_window = max(0.0, (eval_s[48] - eval_s[16]) / 32)
        return {"step_s": step_s, "val_batch_s": val_s, "eval_fixed_s": max(0.0, eval_s[16] - 16 * per_window),
                "eval_window_s": per_window, "load": load, "matmul_gflops": gflops,
                "skipped": [m for m in run.eval.metrics if m in UNCALIBRATED]}
    finally:
        torch.set_num_threads(threads)


def _seconds(fn) -> float:
    """CPU seconds of this thread in fn: its wall time at one thread with the core to itself."""
    start = time.thread_time()
    fn()
    return time.thread_time() - start


class NotCalibrated(LookupError):
    """A model kind with no cached calibration, where the caller asked not to measure one."""


def _key(run, frozen: list[str]) -> str:
    return f"{run.scale}-{kind_key(run, frozen)}"


def _cost(run, frozen: list[str], cache: dict, measured: list, gflops: float, measure: bool = True,
          progress=None) -> tuple[float, list[str]]:
    """Seconds one run of `run` trains and evaluates, from the cached or (with `measure`) a fresh calibration,
    rescaled to the machine's matmul rate now (`gflops`) when it moved since."""
    key = _key(run, frozen)
    if key not in cache:
        if not measure:
            raise NotCalibrated(key)
        if progress:
            progress(len(measured) + 1)
        cache[key] = calibrate(run, frozen)
        measured.append(key)
    c = cache[key]
    t = run.train
    validations = math.ceil(t.steps / t.val_every)
    val = validations * math.ceil(t.val_windows / t.batch_size) * c["val_batch_s"]
    evaluation = c["eval_fixed_s"] + c["eval_window_s"] * run.eval.windows if run.eval.metrics else 0.0
    return (t.steps * c["step_s"] + val + evaluation) * speed_scale(c["matmul_gflops"], gflops), c["skipped"]


def pack(durations: list[float], slots: int, cores: int) -> float:
    """Wall seconds of trials started in order on `slots` slots, each running as soon as one frees; with more
    running than cores, each is slowed by running / cores."""
    slow = max(1.0, min(slots, len(durations)) / max(cores, 1))
    ends = [0.0] * max(1, min(slots, len(durations)))
    for d in durations:
        i = ends.index(min(ends))
        ends[i] += (d + PER_TRIAL_S) * slow
    return max(ends) if durations else 0.0


def estimate(spec, configs: list, concurrency: int, pretrain_cached: bool | None = None, measure: bool = True,
             announce=None) -> dict:
    """{'minutes', 'pretrain_min', 'trials_min', 'calibrated' (kinds measured now), 'skipped', 'pretrain_cached',
    'matmul_gflops' (the machine's rate now), 'speed' (now over the calibrations' rate, 1 within SPEED_BAND)}.
    measure=False reads cached calibrations only (NotCalibrated otherwise): a real sweep spends no time on them.
    `announce(line)` hears, before anything is measured, how many model kinds will be and each as it starts."""
    from zoo.config import load_config
    from zoo.sweep.spec import base_overrides, trial_count

    path = cache_dir("estimate", f"{machine_key()}.json")
    try:
        cache = json.loads(path.read_text())
    except (OSError, ValueError):
        cache = {}
    measured: list[str] = []
    skipped: set[str] = set()
    frozen = list(spec.pretrain.freeze) if spec.pretrain else list(configs[0].train.freeze)
    pretrain = load_config(base_overrides(spec) + list(spec.pretrain.overrides)) if spec.pretrain else None
    runs = [(pretrain, list(pretrain.train.freeze))] if pretrain is not None and not pretrain_cached else []
    runs += [(run, frozen or list(run.train.freeze)) for run in configs]
    todo = len({_key(run, f) for run, f in runs} - set(cache))
    progress = None
    if measure and todo and announce:
        announce(f"  timing {todo} model kind(s) for the estimate, once on this machine (a few training steps and the "
                 f"evaluation each, ~10-60 s at the cpu scale; cached in .cache/estimate; ZOO_ESTIMATE=0 skips)")
        progress = lambda i: announce(f"    model kind {i}/{todo}")
    gflops = matmul_rate()
    pretrain_s = 0.0
    if pretrain is not None and not pretrain_cached:
        pretrain_s, s = _cost(pretrain, runs[0][1], cache, measured, gflops, measure, progress)
        # the pretrain task takes every slot's core: its steps run on that many threads, its evaluation mostly not
        pretrain_s /= max(1.0, min(concurrency, os.cpu_count() or 1) ** 0.5)
        skipped.update(s)
    durations = []
    for run, f in runs[len(runs) - len(configs):]:
        seconds, s = _cost(run, f, cache, measured, gflops, measure, progress)
        durations.append(seconds)
        skipped.update(s)
    n = trial_count(spec)
    if len(durations) < n:  # a search: every sampled trial costs what the base's does
        durations = durations * n
    trials_s = pack(durations, concurrency, os.cpu_count() or 1)
    if measured:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(cache, indent=1))
    rates = [cache[_key(run, f)]["matmul_gflops"] for run, f in runs]
    return {"minutes": (PER_SWEEP_S + pretrain_s + trials_s) / 60, "pretrain_min": pretrain_s / 60,
            "trials_min": trials_s / 60, "calibrated": measured, "skipped": sorted(skipped),
            "pretrain_cached": bool(pretrain_cached), "matmul_gflops": gflops,
            "speed": 1 / speed_scale(statistics.median(rates), gflops) if rates else 1.0}


def describe(e: dict) -> str:
    parts = [f"about {max(1, round(e['minutes']))} min on this machine"]
    if e["pretrain_min"]:
        parts.append(f"pretrain {e['pretrain_min']:.1f} min")
    elif e["pretrain_cached"]:
        parts.append("pretrain cached in the store")
    parts.append(f"trials {e['trials_min']:.1f} min")
    line = "  estimate: " + ", ".join(parts)
    if e["skipped"]:
        line += f" (without {', '.join(e['skipped'])}: not calibrated)"
    if e["speed"] != 1.0:
        line += (f" (rescaled: this machine's matmul runs at {e['speed']:.2f}x its rate when calibrated, "
                 f"{e['matmul_gflops']:.0f} GFLOP/s now)")
    if e["calibrated"]:
        line += f" [calibrated {len(e['calibrated'])} model kind(s) now, cached in .cache/estimate]"
    return line


def pretrain_cached(spec, tracking_uri: str | None) -> bool | None:
    """Whether the store holds this sweep's pretrain (None: no pretrain stage, or a store that cannot be read;
    a local store that does not exist yet is not created)."""
    if not spec.pretrain:
        return None
    from zoo.config import load_config
    from zoo.sweep.pretrain import cached_pretrain
    from zoo.sweep.spec import base_overrides
    from zoo.train import run_key

    uri = resolve_uri(tracking_uri)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        return False
    run = load_config(base_overrides(spec) + list(spec.pretrain.overrides))
    try:
        return cached_pretrain(uri, f"{run_key(run)}-{run.train.steps}steps") is not None
    except Exception:  # noqa: BLE001 (a store that cannot be read: the estimate counts the pretrain)
        return None
