"""`zoo bench sweep`: what a sweep costs beyond its trials, and what the feature cache saves.

- Sweep efficiency: sum of trial time / (wall time x slots) for the same 4-trial tiny sweep on 1 and on 2 slots; wall
  time is the whole `zoo sweep` call (Ray start-up, MLflow store, every trial, the table), trial time each child
  run's MLflow start-to-end.
- Ray + MLflow overhead per trial: (1-slot wall time - the same trials trained in this process without Ray or MLflow,
  the mean of a run before and one after the sweep) / trials, with short trials, as a share of a 60-second trial.
- Scaling from 1 to 2 concurrent trials: 1-slot wall time / 2-slot wall time (2.0 is perfect).
- Feature-cache speedup: one training epoch of batches at the `cpu` scale read from the cache against re-encoding
  the frames with the default encoder; also the earlier numpy read path, for before/after.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from zoo.bench.report import commit, machine, markdown_table
from zoo.store.tags import Role, Tag, tag_filter

GRID = {"fdm": ["add", "at"], "seed": [0, 1]}


def _overrides(steps: int) -> list[str]:
    return ["eval.metrics=[util]", f"train.steps={steps}", f"train.val_every={steps}", f"train.ckpt_every={steps}"]


def sweep_times(steps: int, slots: int, root: Path, log=print) -> tuple[float, list[float], float]:
    """(wall seconds, trial seconds, seconds before the first trial's run and after the last one's) of one 4-trial
    tiny sweep on `slots` concurrent trials."""
    import mlflow

    from zoo.sweep.run import run

    name = f"bench_sweep_{slots}slot_{int(time.time())}"
    sweep = root / f"{name}.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": name, "grid": GRID, "max_concurrent": slots, "resources": {"cpu": 1, "gpu": "auto"},
        "base": {"preset": "act_lam", "scale": "tiny", "data": "shapes", "overrides": _overrides(steps)}}))
    uri = f"sqlite:///{root / 'mlflow.db'}"
    start = time.time()
    code = run(str(sweep), tracking_uri=uri)
    wall = time.time() - start
    if code:
        raise RuntimeError(f"bench sweep {name} failed (exit {code})")
    client = mlflow.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id],
                              tag_filter({Tag.ROLE: Role.TRIAL, Tag.SWEEP: name}))
    trials = [(r.info.end_time - r.info.start_time) / 1000 for r in runs]
    first, last = min(r.info.start_time for r in runs) / 1000, max(r.info.end_time for r in runs) / 1000
    outside = (first - start) + (start + wall - last)
    log(f"[bench] {slots} slot(s): wall {wall:.1f}s, trials {', '.join(f'{t:.1f}' for t in trials)}s, "
        f"{outside:.1f}s before the first and after the last")
    return wall, trials, outside


def direct_times(steps: int, root: Path, log=print) -> list[float]:
    """Seconds to train each trial of the grid in this process, one thread, no Ray and no tracking."""
    from zoo.config import load_config
    from zoo.train import train

    out = []
    for fdm in GRID["fdm"]:
        for seed in GRID["seed"]:
            run = load_config(["preset=act_lam", "scale=tiny", "data=shapes", f"fdm={fdm}", f"seed={seed}",
                               "train.threads=1", "device=cpu", *_overrides(steps),
                               f"train.run_dir='{root / f'direct-{fdm}-{seed}'}'"])
            start = time.perf_counter()
            train(run, None, progress=False)
            out.append(time.perf_counter() - start)
    log(f"[bench] in-process: {', '.join(f'{t:.1f}' for t in out)}s")
    return out


def cache_epochs(repeats: int = 3, threads: int = 1, scale: str = "cpu") -> dict[str, float]:
    """Best-of-`repeats` seconds of one epoch over the scale's training windows, three ways, interleaved."""
    from zoo.config import build_lam, load_config
    from zoo.data.feature_data import FeatureData

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)  # as in a trial
    try:
        run = load_config([f"scale={scale}"])
        lam = build_lam(run)
        data = FeatureData(run.data, run.dims.frames, run.seed, lam.encoder)
        windows = data.splits.train
        batch = int(run.train.batch_size)
        order = np.random.default_rng(0).permutation(len(windows))
        batches = [np.sort(order[lo:lo + batch]) for lo in range(0, len(order), batch)]

        def numpy_read(idx):  # the read path before this benchmark: numpy gather, numpy fp16 -> fp32
            return torch.from_numpy(np.asarray(data.feats[windows.frame_index[idx]], dtype=np.float32))

        @torch.no_grad()
        def reencode(idx):
            return lam.encoder(torch.from_numpy(windows.frames(idx)))

        ways = {"cached": lambda idx: data.batch("train", idx), "cached, numpy read (before)": numpy_read,
                "re-encoding": reencode}
        assert torch.equal(ways["cached"](batches[0]), numpy_read(batches[0]))  # same values both ways
        best = dict.fromkeys(ways, float("inf"))
        for _ in range(repeats):
            for name, get in ways.items():
                start = time.perf_counter()
                for idx in batches:
                    get(idx)
                best[name] = min(best[name], time.perf_counter() - start)
        best["frames"] = float(len(windows) * windows.frames_per_window)
        return best
    finally:
        torch.set_num_threads(previous)


def measure(steps: int = 900, repeats: int = 3, overhead_steps: int = 50, log=print) -> dict:
    cache = cache_epochs(repeats)
    log("[bench] cache epochs: " + ", ".join(f"{k} {v:.3f}s" for k, v in cache.items() if k != "frames"))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        # overhead from short trials: the in-process baseline's noise on a shared machine grows with trial length,
        # the overhead does not; measured before and after the sweep, so a load that drifts cancels
        before = direct_times(overhead_steps, root, log)
        short = sweep_times(overhead_steps, 1, root, log)
        after = direct_times(overhead_steps, root, log)
        one = sweep_times(steps, 1, root, log)
        two = sweep_times(steps, 2, root, log)
    direct = [(a + b) / 2 for a, b in zip(before, after, strict=True)]
    return {"steps": steps, "repeats": repeats, "overhead_steps": overhead_steps, "cache": cache, "direct": direct,
            "short": short, "slots": {1: one, 2: two}}


def report(result: dict) -> str:
    cache, direct, slots = result["cache"], result["direct"], result["slots"]
    n = len(direct)
    rows = []
    for k, (wall, trials, _) in slots.items():
        rows.append([str(k), f"{wall:.1f}", f"{np.mean(trials):.1f}", f"{sum(trials) / (wall * k):.2f}"])
    wall1, wall2 = slots[1][0], slots[2][0]
    short_wall, _, fixed = result["short"]  # fixed: once per sweep (Ray start and stop, store, table)
    overhead = (short_wall - fixed - sum(direct)) / n  # per trial: in each trial's run beyond training, and between
    eff2 = sum(slots[2][1]) / (wall2 * 2)
    frames = cache["frames"]
    cache_rows = [[k, f"{v:.3f}", f"{frames / v:.0f}", f"{cache['re-encoding'] / v:.1f}"]
                  for k, v in cache.items() if k != "frames"]
    speedup = cache["re-encoding"] / cache["cached"]
    lines = [
        (f"Measured by `zoo bench sweep --steps {result['steps']} --overhead-steps {result['overhead_steps']}` at "
         f"commit `{commit()}`."),
        f"Machine: {machine()}.",
        "",
        (f"The same 4 trials (act_lam at scale=tiny, fdm add/at x seeds 0/1, util metrics, 1 CPU and 1 torch thread "
         f"each) as a sweep of {result['steps']}-step trials on 1 and on 2 slots:"),
        "",
        markdown_table(["slots", "wall s", "mean trial s", "efficiency"], rows),
        "",
        (f"- sweep efficiency on 2 slots = {eff2:.2f} (target >= 0.8): "
         f"{'met' if eff2 >= 0.8 else f'missed by {0.8 - eff2:.2f}'}"),
        (f"- Ray + MLflow overhead per trial, from the same 4 trials at {result['overhead_steps']} steps: a 1-slot "
         f"sweep of {short_wall:.1f} s, of which {fixed:.1f} s come before the first trial's run and after the last "
         f"one's (Ray start and stop, the store, the table: once per sweep), against {sum(direct):.1f} s trained "
         f"in-process without Ray or MLflow (mean of a run before and one after the sweep) = {overhead:.1f} s per "
         f"trial, {100 * overhead / 60:.1f}% of a 60-second trial (target < 5%): "
         f"{'met' if overhead / 60 < 0.05 else 'missed'}; with the once-per-sweep part spread over the 4 trials "
         f"{100 * (overhead + fixed / n) / 60:.1f}%"),
        f"- scaling 1 -> 2 concurrent trials: {wall1 / wall2:.2f}x (2.00 is perfect)",
        "",
        (f"Feature cache at scale=cpu: one epoch of {int(frames)} frames in batches, 1 torch thread, best of "
        f"{result.get('repeats', 3)} interleaved:"),
        "",
        markdown_table(["read path", "epoch s", "frames/s", "x re-encoding"], cache_rows),
        "",
        (f"- cached vs re-encoding = {speedup:.1f}x (target >= 5x): "
        f"{'met' if speedup >= 5 else f'missed by {5 - speedup:.1f}x'}"),
    ]
    return "\n".join(lines)
