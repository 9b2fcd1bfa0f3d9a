"""Randomised kill-and-resume of a 4-trial tiny sweep with a pretrain stage (issue 16's acceptance check).

Each repetition starts `zoo sweep`, kills its whole process group with SIGKILL after a random delay, resumes it with
`--resume` (or without it, when the kill came before the sweep recorded anything) until it exits 0, and checks the store: 1 parent, 1 pretrain run and 4 trials, all FINISHED, no stale
error tag, no (metric, step) logged twice.

    python benchmarks/kill_resume.py [--repeats 5] [--seed 0]
"""
from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mlflow
import yaml

from zoo.store.tags import Role, Tag

FEW = ["train.steps=30", "train.val_every=5", "train.ckpt_every=5"]



def check(uri: str) -> list[str]:
    client = mlflow.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("lam-zoo").experiment_id], max_results=1000)
    problems = []
    roles = sorted(r.data.tags.get(Tag.ROLE, "?") for r in runs)
    if roles != [Role.PARENT, Role.PRETRAIN] + [Role.TRIAL] * 4:
        problems.append(f"runs: {roles}")
    for r in runs:
        if r.info.status != "FINISHED":
            problems.append(f"{r.info.run_name}: {r.info.status}")
        if Tag.ERROR in r.data.tags:
            problems.append(f"{r.info.run_name}: zoo.error={r.data.tags[Tag.ERROR]}")
        for key in r.data.metrics:
            steps = [m.step for m in client.get_metric_history(r.info.run_id, key)]
            if len(steps) != len(set(steps)):
                problems.append(f"{r.info.run_name}: {key} logged twice at a step")
    return problems


def once(folder: Path, delay: float) -> tuple[int, list[str]]:
    sweep = folder / "t_kill.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "t_kill", "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[util]", *FEW]},
        "pretrain": {"overrides": ["eval.metrics=[probe]", *FEW], "freeze": ["adapter", "idm"]},
        "grid": {"fdm": ["add", "at"], "seed": [0, 1]}, "max_concurrent": 2}))
    uri = f"sqlite:///{folder / 'mlflow.db'}"
    cmd = [sys.executable, "-m", "zoo.cli", "sweep", str(sweep), "--tracking-uri", uri]
    env = {**os.environ, "ZOO_HOME": str(folder)}
    with open(folder / "driver.log", "w") as log:
        driver = subprocess.Popen(cmd, cwd=folder, env=env, start_new_session=True, stdout=log, stderr=log)
    time.sleep(delay)
    try:
        os.killpg(driver.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    driver.wait()
    resumes = 0
    while True:
        resumes += 1
        # killed before the sweep recorded anything: run it again, as its one-line error says
        again = cmd + ["--resume"] if (folder / ".cache" / "ray" / "t_kill.json").exists() else cmd
        with open(folder / f"resume{resumes}.log", "w") as log:
            done = subprocess.run(again, cwd=folder, env=env, stdout=log, stderr=log, check=False)
        if done.returncode == 0 or resumes == 3:
            break
    return resumes, check(uri) + ([] if done.returncode == 0 else [f"resume exit {done.returncode}"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--delay", type=float, help="kill after this many seconds (default: random, 3 to 30)")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    failures = 0
    for i in range(args.repeats):
        delay = args.delay if args.delay is not None else rng.uniform(3, 30)
        folder = Path(tempfile.mkdtemp(prefix="kill_resume-"))
        resumes, problems = once(folder, delay)
        failures += bool(problems)
        print(f"run {i + 1}: killed after {delay:4.1f} s, {resumes} resume(s): "
              f"{'ok' if not problems else '; '.join(problems) + f' (kept: {folder})'}", flush=True)
        if not problems:
            shutil.rmtree(folder, ignore_errors=True)
    print(f"{args.repeats - failures}/{args.repeats} ended with 1 parent, 1 pretrain and 4 trials FINISHED, no error "
          "tag, no step twice")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
