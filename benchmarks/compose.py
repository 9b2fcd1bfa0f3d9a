"""Validating sweep files and building RESULTS.md, at an earlier commit against this checkout, side by side.

    python benchmarks/compose.py [--before COMMIT] [--rounds 2] [--results]

Each measurement is a fresh process (as `zoo sweep --dry-run` and `zoo results` are), the two codes alternating
so that load on a shared machine falls on both; the ratio is what to read. The earlier commit runs from a temporary
git worktree on this checkout's venv.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ("learning_ladder", "component_ablation", "efficiency", "fdm_conditioning")
LOAD = "import sys, time; t = time.perf_counter(); from zoo.sweep.spec import load; load(sys.argv[1]); " \
       "print(time.perf_counter() - t)"


def _seconds(code: Path, args: list[str], env: dict) -> float:
    started = time.perf_counter()
    env = {**env, "PYTHONPATH": str(code), "ZOO_RECORD": str(code / "results")}  # each code's own record
    subprocess.run([sys.executable, *args], cwd=code, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="10b23a1", help="the earlier commit (default: before compose-once)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--results", action="store_true", help="also time `zoo results` against an empty store")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before), args.before], check=True,
                       capture_output=True)
        try:
            env = {**os.environ, "ZOO_ESTIMATE": "0", "ZOO_HOME": tmp, "OMP_NUM_THREADS": "1"}
            jobs = [(f"validate {name}", ["-c", LOAD, name]) for name in SWEEPS]
            if args.results:
                store = f"sqlite:///{tmp}/empty.db"
                jobs.append(("zoo results (record only)", ["-m", "zoo.cli", "results", "--tracking-uri", store,
                                                           "--out", f"{tmp}/RESULTS.md"]))
            print(f"{'what':<30} {'before s':>9} {'after s':>9} {'after/before':>13}   ({args.before} -> checkout)")
            for what, command in jobs:
                times = {"before": [], "after": []}
                for _ in range(args.rounds if "results" not in what else 1):
                    times["before"].append(_seconds(before, command, env))
                    times["after"].append(_seconds(ROOT, command, env))
                b, a = statistics.median(times["before"]), statistics.median(times["after"])
                print(f"{what:<30} {b:>9.1f} {a:>9.1f} {a / b:>13.2f}", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before)], check=False,
                           capture_output=True)


if __name__ == "__main__":
    main()
