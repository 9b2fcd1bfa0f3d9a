"""`zoo bench efficiency|sweep|eval|flops`: measured side by side in one run, written into BENCHMARKS.md."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from registry import ConfigError
from zoo import state_root


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="zoo bench", description=__doc__)
    sub = parser.add_subparsers(dest="bench", required=True)
    eff = sub.add_parser("efficiency", help="paper Tab. 15: params, GFLOPs, peak memory, frames/s per row")
    eff.add_argument("--scale", default="paper", choices=["paper", "cpu", "tiny"])
    eff.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    eff.add_argument("--rounds", type=int, default=3, help="timed steps per model, interleaved (default 3)")
    eff.add_argument("--warmup", type=int, default=1, help="untimed rounds first (default 1)")
    eff.add_argument("--presets", nargs="+", help="a subset of the rows (default: all six)")
    eff.add_argument("--bf16", action="store_true", help="bf16 autocast (CUDA only; the paper is FP32)")
    eff.add_argument("--compile", action="store_true", help="torch.compile each model")
    eff.add_argument("--profile", action="store_true", help="instead: profile act_lam's training step at --scale")
    eff.add_argument("--threads", type=int, default=0, help="torch threads (default 0: torch's default)")
    sw = sub.add_parser("sweep", help="sweep efficiency, Ray + MLflow overhead, scaling, feature-cache speedup")
    sw.add_argument("--steps", type=int, default=900, help="training steps per trial (default 900, ~20 s)")
    sw.add_argument("--overhead-steps", type=int, default=50, help="steps per trial for the overhead (default 50)")
    sw.add_argument("--repeats", type=int, default=3, help="cache epochs of each kind (default 3)")
    ev = sub.add_parser("eval", help="util + rollout evaluation time per 1000 windows, before and after, per FDM")
    ev.add_argument("--scale", default="cpu", choices=["paper", "cpu", "tiny"])
    ev.add_argument("--fdms", nargs="+", help="a subset of the FDM configs (default: all of zoo/conf/fdm)")
    ev.add_argument("--windows", type=int, default=200, help="test windows per model (default 200)")
    ev.add_argument("--rounds", type=int, default=3, help="timed rounds, interleaved (default 3)")
    ev.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    fl = sub.add_parser("flops", help="a training step's achieved FLOP/s against this machine's matmul FLOP/s")
    fl.add_argument("--scale", default="cpu", choices=["paper", "cpu", "tiny"])
    fl.add_argument("--rounds", type=int, default=5, help="timed steps per kind (default 5)")
    fl.add_argument("--threads", type=int, default=1, help="torch threads (default 1: a sweep trial's)")
    for p in (eff, sw, ev, fl):
        p.add_argument("--out", type=Path, default=None, help="the Markdown file to update (default: BENCHMARKS.md in the project folder)")
        p.add_argument("--no-write", action="store_true", help="print only")
    return parser


def main(argv: list[str]) -> int:
    from zoo.bench.report import write_section

    args = _parser().parse_args(argv)
    try:
        if args.bench == "efficiency":
            import torch

            from zoo.bench import efficiency

            if args.threads > 0:  # fewer threads than cores keep small ops from waiting on a busy core
                torch.set_num_threads(args.threads)
            if args.profile:
                body = efficiency.profile_report(efficiency.training_profile(args.scale))
                section = f"Training step profile, scale={args.scale}"
            elif args.rounds < 1 or args.warmup < 0:
                raise ConfigError("bench efficiency: --rounds must be >= 1 and --warmup >= 0")
            else:
                rows = efficiency.measure(args.scale, args.device, args.presets or efficiency.ROWS, args.rounds,
                                          args.warmup, bf16=args.bf16, compile=args.compile)
                body = efficiency.report(rows, args.scale, args.device, args.rounds, args.bf16, args.compile)
                section = f"Efficiency (paper Tab. 15), scale={args.scale}, device={args.device}"
        elif args.bench == "eval":
            import torch

            from zoo.bench import evaluation

            if args.threads > 0:
                torch.set_num_threads(args.threads)
            rows = evaluation.measure(args.scale, args.fdms, args.windows, args.rounds)
            body = evaluation.report(rows, args.scale, args.rounds)
            section = f"Evaluation: incremental, shared rollouts (issue 26), scale={args.scale}"
        elif args.bench == "flops":
            import torch

            from zoo.bench import flops

            if args.rounds < 1 or args.threads < 1:
                raise ConfigError("bench flops: --rounds and --threads must be >= 1")
            torch.set_num_threads(args.threads)
            body = flops.report(flops.measure(args.scale, args.rounds))
            section = f"Training FLOP/s against the matmul limit, scale={args.scale}, {args.threads} thread(s)"
        else:
            from zoo.bench import sweep

            if min(args.steps, args.repeats, args.overhead_steps) < 1:
                raise ConfigError("bench sweep: --steps, --overhead-steps and --repeats must be >= 1")
            result = sweep.measure(args.steps, args.repeats, args.overhead_steps)
            body, section = sweep.report(result), "Sweep throughput and the feature cache"
    except ConfigError as err:
        print(f"zoo: error: {err}", file=sys.stderr)
        return 2
    print(body)
    if not args.no_write:
        out = args.out or state_root() / "BENCHMARKS.md"
        write_section(out, section, body)
        print(f"\nwritten to {out}")
    return 0
