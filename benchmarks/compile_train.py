"""Compiled against eager training at a scale, side by side in one run, one torch thread (issue 43).

    python benchmarks/compile_train.py steps      # per-step ms, eager vs compiled, and the optimizer variants
    python benchmarks/compile_train.py warm       # a fresh process's compile on the cache `steps` filled
    python benchmarks/compile_train.py trial      # whole FDM trials (subprocesses): eager, compiled cold, warm cache

`steps`: the pretrain step (act_lam, loss=paper) and the FDM trial's step (adapter, IDM and decoder frozen,
loss=state at lambda_rollout 0: the paper's teacher-forced objective), each as a compiled and an eager copy of one
model, timed in alternating rounds so that load from other jobs falls on both alike. Compile time is the first
compiled calls' wall time minus an eager step. The AdamW variants (for-loop, foreach, fused) are timed the same way
on eager copies.
`trial`: `zoo.train.train` of one FDM trial (random frozen parts; the time does not depend on the weights), no final
evaluation (it runs eager either way), each in a fresh process: eager, compiled with an empty inductor cache, and
compiled again on that cache (what every trial after a sweep's first meets).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STEPS = {"pretrain": ("paper", [], []),
         "fdm trial": ("state", ["adapter", "idm", "decoder"], ["loss.lambda_rollout=0"])}


def _step(name: str, scale: str, compile: bool = False, optimizer: dict | None = None):
    import torch

    from zoo.config import build_lam, load_config, loss_config
    from zoo.metrics.efficiency import Clip, TrainStep

    loss, frozen, extra = STEPS[name]
    cfg = load_config(["preset=act_lam", f"scale={scale}", f"loss={loss}", *extra])
    torch.manual_seed(0)
    lam = build_lam(cfg)
    lam.freeze(frozen)
    d = cfg.dims
    step = TrainStep(lam, Clip(frames=(int(cfg.train.batch_size), d.frames, d.grid**2, d.feat)), device="cpu",
                     loss_cfg=loss_config(cfg), lr=float(cfg.train.lr), compile=compile)
    if optimizer is not None:
        step.opt = torch.optim.AdamW(step.params, lr=float(cfg.train.lr), **optimizer)
    return step


def steps(scale: str, rounds: int, names: list[str]) -> dict:
    import torch

    torch.set_num_threads(1)
    out = {}
    for name in names:
        eager, compiled = _step(name, scale), _step(name, scale, compile=True)
        eager.timed()
        first = [compiled.timed() for _ in range(3)]  # the first call compiles; the second may recompile once
        variants = {"for-loop": _step(name, scale, optimizer={"foreach": False}),
                    "foreach": _step(name, scale, optimizer={"foreach": True}),
                    "fused": _step(name, scale, optimizer={"fused": True})}
        for v in variants.values():
            v.timed()
        times = {k: [] for k in ("eager", "compiled", *variants)}
        for _ in range(rounds):
            times["eager"].append(eager.timed())
            times["compiled"].append(compiled.timed())
            for k, v in variants.items():
                times[k].append(v.timed())
        med = {k: statistics.median(v) for k, v in times.items()}
        out[name] = {"ms": {k: 1000 * v for k, v in med.items()},
                     "compile_s": sum(first) - 3 * med["compiled"], "first_calls_s": first}
        print(name, json.dumps(out[name], indent=1), flush=True)
    return out


def warm(scale: str, names: list[str]) -> dict:
    """In a fresh process on the inductor cache `steps` filled (TORCHINDUCTOR_CACHE_DIR): the first compiled calls,
    i.e. what the compile costs a trial that finds its graphs cached."""
    import torch

    torch.set_num_threads(1)
    out = {}
    for name in names:
        eager, compiled = _step(name, scale), _step(name, scale, compile=True)
        eager.timed()
        start = time.perf_counter()
        first = [compiled.timed() for _ in range(3)]
        wall = time.perf_counter() - start
        step = statistics.median([eager.timed() for _ in range(3)])
        out[name] = {"first_calls_s": first, "compile_s": wall - 3 * step, "eager_step_s": step}
        print(name, out[name], flush=True)
    return out


def _trial_child(scale: str, n: int, compile: bool) -> None:
    """One FDM trial's training in this process; prints its wall seconds and the compile share."""
    from zoo.config import load_config
    from zoo.train import train

    cfg = load_config(["preset=act_lam", f"scale={scale}", "data=shapes", "loss=state", "loss.lambda_rollout=0",
                       "train.freeze=[adapter,idm,decoder]", f"train.steps={n}", "train.val_every=100",
                       "train.ckpt_every=100", "train.lr=1e-3", "train.threads=1", "eval.metrics=[]",
                       f"train.compile={str(compile).lower()}", f"train.run_dir={tempfile.mkdtemp()}"])
    start = time.perf_counter()
    cpu = time.process_time()
    train(cfg, progress=False)
    print(json.dumps({"wall_s": time.perf_counter() - start, "cpu_s": time.process_time() - cpu}))


def trial(scale: str, n: int, cache: str | None = None) -> dict:
    """`cache`: an inductor cache that already holds these graphs (e.g. from `steps`): the cold run is skipped."""
    runs = [("eager", False), ("compiled, warm cache", True), ("eager again", False)]
    if cache is None:
        cache = tempfile.mkdtemp(prefix="inductor-")  # empty: the first compiled run compiles cold
        runs.insert(1, ("compiled, cold cache", True))
    out = {}
    runs.insert(0, ("data cache (not a result)", False))  # builds the world and its feature cache, untimed
    for label, compile in runs:
        env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache, "OMP_NUM_THREADS": "1"}
        start = time.perf_counter()
        steps = 1 if label.startswith("data") else n
        res = subprocess.run([sys.executable, __file__, "_child", "--scale", scale, "--trial-steps", str(steps),
                              *(["--compile"] if compile else [])], env=env, capture_output=True, text=True, check=False)
        if res.returncode:
            sys.exit(res.stderr[-3000:])
        child = json.loads(res.stdout.strip().splitlines()[-1])
        out[label] = {"train_s": child["wall_s"], "train_cpu_s": child["cpu_s"],
                      "process_s": time.perf_counter() - start}
        print(label, out[label], flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("what", choices=["steps", "warm", "trial", "_child"])
    p.add_argument("--scale", default="cpu")
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--trial-steps", type=int, default=200)
    p.add_argument("--compile", action="store_true")
    p.add_argument("--only", action="append", choices=list(STEPS), help="steps, warm: this step kind (repeatable)")
    p.add_argument("--json", type=Path)
    p.add_argument("--cache", help="trial: an inductor cache folder already holding the graphs")
    a = p.parse_args()
    if a.what == "_child":
        return _trial_child(a.scale, a.trial_steps, a.compile)
    if a.what == "warm":
        res = warm(a.scale, a.only or list(STEPS)[::-1])
    else:
        res = steps(a.scale, a.rounds, a.only or list(STEPS)) if a.what == "steps" else trial(a.scale, a.trial_steps, a.cache)
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
