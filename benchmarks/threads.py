"""Two `zoo train` processes side by side on one machine, under three thread settings (issue 26, item 6).

    python benchmarks/threads.py [--steps 60] [--preset baseline]

Each setting starts two trainings of the same config at once and reads each one's seconds per step from its MLflow
train/loss timestamps (steps 10 to the last, so start-up and data loading are left out). `threads=N` is
`train.threads=N`; 0 is the default (the cores divided among the trainers running, zoo/cores.py), and a thread
count equal to the cores is what torch does by itself. Run it on an otherwise idle machine; it prints a markdown
table of the ratios, each setting measured in the same run.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import mlflow

from zoo.cores import cores


def side_by_side(threads: int, steps: int, preset: str, work: Path) -> list[float]:
    """Seconds per step of each of two trainings started together with train.threads=threads."""
    uri = f"sqlite:///{work / f'threads{threads}.db'}"
    procs = [subprocess.Popen(
        [str(Path(sys.executable).parent / "zoo"), "train", f"preset={preset}", "scale=cpu", f"seed={i}", f"train.steps={steps}",
         f"train.threads={threads}", f"train.val_every={steps}", f"train.ckpt_every={steps}", "eval.metrics=[]",
         f"train.run_dir={work / f'run{threads}-{i}'}", f"tracking.uri={uri}", "tracking.system_metrics=0"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for i in range(2)]
    for proc in procs:
        _, err = proc.communicate()
        if proc.returncode:
            raise SystemExit(f"zoo train failed (threads={threads}):\n{err[-2000:]}")
    client = mlflow.MlflowClient(uri)
    per_step = []
    for run in client.search_runs([e.experiment_id for e in client.search_experiments()]):
        history = {m.step: m.timestamp for m in client.get_metric_history(run.info.run_id, "train/loss")}
        per_step.append((history[steps] - history[10]) / 1000 / (steps - 10))
    return per_step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--preset", default="baseline")
    args = parser.parse_args()
    n = cores()
    settings = {0: "0 (default: the cores shared)", 1: "1 each", n: f"{n} each (torch's own default)"}
    with tempfile.TemporaryDirectory() as tmp:
        results = {t: side_by_side(t, args.steps, args.preset, Path(tmp)) for t in settings}
    base = sum(results[0]) / 2
    print(f"Two `zoo train preset={args.preset} scale=cpu` side by side, {args.steps} steps, {n} cores, "
          f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} at the end.\n")
    print("| train.threads | s/step, process 1 | s/step, process 2 | x the default |")
    print("|---|---|---|---|")
    for t, label in settings.items():
        a, b = results[t]
        print(f"| {label} | {a:.3f} | {b:.3f} | {(a + b) / 2 / base:.2f} |")


if __name__ == "__main__":
    main()
