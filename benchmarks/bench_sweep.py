"""Sweep efficiency: sum of trial time / (wall time x slots) for a 4-trial tiny sweep on 2 slots (target >= 0.8).

    .venv/bin/python benchmarks/bench_sweep.py [--steps 150]

Trial time is each child run's MLflow start-to-end (worker start, training, final metrics); wall time is the whole
`zoo sweep` call, Ray start-up included.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import mlflow
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from zoo.sweep.run import run  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=150, help="training steps per trial")
    parser.add_argument("--slots", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "bench_sweep.yaml"
        sweep.write_text(yaml.safe_dump({
            "name": "bench_sweep", "grid": {"fdm": ["add", "at"], "seed": [0, 1]}, "max_concurrent": args.slots,
            "base": {"preset": "act_lam", "scale": "tiny", "data": "shapes",
                     "overrides": ["eval.metrics=[util]", f"train.steps={args.steps}", "train.val_every=50",
                                   "train.ckpt_every=50"]},
        }))
        uri = f"sqlite:///{Path(tmp) / 'mlflow.db'}"
        start = time.time()
        code = run(str(sweep), tracking_uri=uri)
        wall = time.time() - start
        client = mlflow.MlflowClient(uri)
        runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id],
                                  "tags.`zoo.role` = 'trial'")
        trial_s = [(r.info.end_time - r.info.start_time) / 1000 for r in runs]
    print(f"\nexit code {code}; {len(trial_s)} trials of {args.steps} steps on {args.slots} slots")
    print(f"  trial times (s): {', '.join(f'{t:.1f}' for t in trial_s)}")
    print(f"  wall time (s):   {wall:.1f}")
    print(f"  sweep efficiency = sum(trial) / (wall x slots) = {sum(trial_s) / (wall * args.slots):.2f} (target 0.8)")
    return code


if __name__ == "__main__":
    sys.exit(main())
