"""The `zoo` command line."""
from __future__ import annotations

import argparse
import importlib
import sys

from registry import ConfigError
from zoo.checkpoint import CheckpointError
from zoo.data.errors import DataError
from zoo.diskfull import hush_logs
from zoo.stopping import sigterm_as_ctrl_c


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (its default prints the whole usage first)."""

    def error(self, message):
        where = "" if self.prog == "zoo" else f"{self.prog}: "  # `zoo: error: zoo: ...` says zoo twice
        self.exit(2, f"zoo: error: {where}{message} (see {self.prog} --help)\n")


def port(text: str) -> int:
    value = int(text) if text.lstrip("-").isdigit() else -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {text!r}: use 1-65535, or 0 for a free one")
    return value


def positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= 1")
    return int(text)


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    parser = Parser(prog="zoo", description="Run and compare latent action model ablations.")
    parser.add_argument("--version", action="version", version=f"zoo (lam-zoo) {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    ls = sub.add_parser("list", help="registered components and presets with parameter counts")
    ls.add_argument("slot", nargs="?", help="one slot: encoder, processor, adapter, idm, bottleneck, fdm, decoder, "
                    "metrics (the metric families), presets, or sweeps")
    ls.add_argument("--scale", default="paper", help="scale for the parameter counts (tiny, cpu, paper)")
    ls.add_argument("--pattern", default="*", help="wildcard on component names, e.g. '*a*'")
    ls.add_argument("--json", action="store_true", help="one JSON object")

    train = sub.add_parser("train", help="train one model: zoo train preset=act_lam scale=cpu loss.lambda_v=0")
    train.add_argument("overrides", nargs="*", help="hydra-style key=value overrides")
    train.add_argument("--resume", action="store_true", help="continue from the run directory's last checkpoint")
    train.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")
    train.add_argument("--cfg", choices=["job"], help="print the composed config and exit (Hydra's --cfg job)")
    train.add_argument("-m", "--multirun", action="store_true", help=argparse.SUPPRESS)  # Hydra's: points to sweep

    ev = sub.add_parser("eval", help="the paper's metrics on a trained model: zoo eval RUN_ID_OR_CHECKPOINT")
    ev.add_argument("target", help="an MLflow run id, a run directory or a checkpoint directory")
    ev.add_argument("--metrics", nargs="+", help="metric families (default: the run's eval.metrics)")
    ev.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    plan = sub.add_parser("plan", help="visual planning with a trained model: zoo plan RUN_ID --task shapes-reach")
    plan.add_argument("target", help="an MLflow run id, a run directory or a checkpoint directory")
    plan.add_argument("--task", nargs="+", help="shapes-reach, shapes-push, pusht (default: eval.planning.tasks)")
    plan.add_argument("--episodes", type=positive, help="episodes per task (default: eval.planning.episodes)")
    plan.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    sweep = sub.add_parser("sweep", help="run a YAML sweep on Ray Tune, logged to MLflow: zoo sweep fdm_conditioning")
    sweep.add_argument("file", help="a sweep file, or a bare name looked up in sweeps/ (zoo list sweeps)")
    sweep.add_argument("overrides", nargs="*", help="dotted overrides of the sweep file, e.g. base.scale=tiny")
    sweep.add_argument("--resume", action="store_true", help="continue the last run of this sweep")
    sweep.add_argument("--address", help="join an existing Ray cluster (e.g. 127.0.0.1:6379)")
    sweep.add_argument("--tracking-uri", help="MLflow store, e.g. http://127.0.0.1:5000")
    sweep.add_argument("--max-concurrent", type=int, help="trials at once (default: the sweep's max_concurrent)")
    sweep.add_argument("--storage-path", help="Tune's trial storage: a folder, or a URI every node reaches (s3://...) "
                       "on a multi-node cluster (default: .cache/ray)")
    sweep.add_argument("--dry-run", action="store_true", help="expand and validate every trial, print them, train nothing")

    table = sub.add_parser("table", help="a sweep's ablation table from MLflow: zoo table fdm_conditioning")
    table.add_argument("sweep", nargs="+", help="a sweep name, a sweep file or a parent run id; or the ids of runs to "
                       "compare side by side (zoo train runs)")
    table.add_argument("--format", choices=["md", "latex", "csv"], help="default: from --out's suffix, else md")
    table.add_argument("--metrics", nargs="+", help="columns (default: the sweep's report.metrics), e.g. util/U@8")
    table.add_argument("--out", help="also write the table to this file")
    table.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    report = sub.add_parser("report", help="one self-contained HTML report of a sweep: zoo report fdm_conditioning")
    report.add_argument("sweep", help="a sweep name, a sweep file or a parent run id")
    report.add_argument("--out", help="the HTML file (default: reports/<sweep>.html at the project root)")
    report.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    results = sub.add_parser("results", help="RESULTS.md: the paper's numbers and claims beside ours, per sweep")
    results.add_argument("sweeps", nargs="*", help="default: every sweep file with report.paper or report.claims")
    results.add_argument("--out", help="default: RESULTS.md at the project root")
    results.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")
    results.add_argument("--replace-finished", action="store_true",
                         help="an assembled table takes each point from the newest part that finished it (default: "
                              "the first; the trials left out are listed either way)")

    export = sub.add_parser("export", help="a finished sweep to a folder of text files: zoo export fdm_conditioning")
    export.add_argument("sweep", help="a sweep name, a sweep file or a parent run id")
    export.add_argument("--out", help="the folder (default: results/<sweep>-<parent id>, the project's record)")
    export.add_argument("--checkpoints", action="store_true", help="also each run's checkpoint (large)")
    export.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    imp = sub.add_parser("import", help="exported sweeps into an MLflow store or server: zoo import results/")
    imp.add_argument("folder", help="a folder `zoo export` wrote, or a folder of them (results/)")
    imp.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    ui = sub.add_parser("ui", help="the MLflow UI on this project's store, bound to 127.0.0.1")
    ui.add_argument("--port", type=port, default=0, help="default: a free port")
    ui.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    demo = sub.add_parser("demo", help="a 2-minute sweep that learns, then its table: zoo demo (zoo/sweeps/demo.yaml)")
    demo.add_argument("--tracking-uri", help="MLflow store (default: sqlite under mlruns/ at the project root)")

    new = sub.add_parser("new", help="scaffold your own component in the project folder: zoo new idm my_idm")
    new.add_argument("slot", help="the slot: " + ", ".join(_scaffold_slots()))
    new.add_argument("name", help="the component's name, a Python identifier (also its module and YAML file)")

    sub.add_parser("data", help="make or inspect datasets (zoo data make|info ...)", add_help=False)
    sub.add_parser("bench", help="measure and write BENCHMARKS.md (zoo bench efficiency|sweep ...)", add_help=False)
    return parser, sub.choices


def _scaffold_slots() -> list[str]:
    from zoo.scaffold import TEMPLATES

    return list(TEMPLATES)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lam-zoo")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _no_repeated_keys(command: str, overrides: list[str]) -> None:
    """`seed=1 seed=2` on one command line would keep one of them silently."""
    seen = {}
    for text in overrides:
        key = text.split("=", 1)[0].lstrip("+~")
        if key in seen and "=" in text:
            raise ConfigError(f"zoo {command}: '{key}' is set twice ({seen[key]} and {text}); give each key once")
        seen[key] = text


def parse(argv: list[str]) -> argparse.Namespace:
    """Flags and overrides in any order (`zoo sweep NAME --dry-run base.scale=tiny`): argparse cannot intermix
    positionals and flags across subcommands, so the subcommand's own parser reads its arguments."""
    parser, commands = _parser()
    wants_help = bool({"-h", "--help"} & set(argv[1:]))  # help needs no file, for every subcommand
    if argv[:1] == ["sweep"] and not wants_help and not [a for a in argv[1:] if not a.startswith("-")]:
        from zoo.sweep.spec import sweep_names

        commands["sweep"].error(f"give a sweep file or name, e.g. zoo sweep fdm_conditioning (shipped and in "
                                f"./sweeps: {', '.join(sweep_names())})")
    if argv and argv[0] in commands:
        args = commands[argv[0]].parse_intermixed_args(argv[1:])
        args.command = argv[0]
        return args
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["data"]:  # the data tool owns its own arguments
        from zoo.data.cli import main as data_main

        return _tool(data_main, argv)
    if argv[:1] == ["bench"]:  # so does the benchmark tool
        from zoo.bench import main as bench_main

        return _tool(bench_main, argv)
    args = parse(argv)
    hush_logs()  # a full disk's tracebacks go to the details log, not the terminal
    try:
        return _run(args)
    except (ConfigError, CheckpointError, DataError) as err:  # one of them may say a disk is full: so will the line
        print(f"zoo: error: {_disk_full_line(err, args) or err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        again = " --resume continues from the last checkpoint;" if args.command in ("train", "sweep") else ""
        print(f"zoo: interrupted ({args.command});{again} what was logged and checkpointed is kept", file=sys.stderr)
        return 130
    except Exception as err:
        line = _disk_full_line(err, args)
        if line is None:
            raise
        print(f"zoo: error: {line}", file=sys.stderr)
        return 2


def _command(name: str):
    """A subcommand's module, imported when it runs: each pulls in torch, MLflow or Ray."""
    return importlib.import_module(f"zoo.commands.{name}")


def _sweep(args: argparse.Namespace) -> int:
    from zoo.sweep.run import run

    return run(args.file, args.overrides, resume=args.resume, address=args.address, tracking_uri=args.tracking_uri,
               max_concurrent=args.max_concurrent, is_dry_run=args.dry_run, storage_path=args.storage_path)


COMMANDS = {  # subcommand -> what it runs, with the parsed arguments
    "list": lambda a: _command("list").main(a.slot, a.scale, a.json, a.pattern),
    "train": lambda a: _command("train").main(a.overrides, resume=a.resume, tracking_uri=a.tracking_uri,
                                              print_cfg=a.cfg),
    "eval": lambda a: _command("eval").main(a.target, a.metrics, a.tracking_uri),
    "plan": lambda a: _command("plan").main(a.target, a.task, a.episodes, a.tracking_uri),
    "sweep": _sweep,
    "table": lambda a: _command("table").main(a.sweep, a.format, a.metrics, a.out, a.tracking_uri),
    "report": lambda a: _command("report").main(a.sweep, a.out, a.tracking_uri),
    "results": lambda a: _command("results").main(a.sweeps, a.out, a.tracking_uri, a.replace_finished),
    "export": lambda a: _command("export").main(a.sweep, a.out, a.checkpoints, a.tracking_uri),
    "import": lambda a: _command("import_").main(a.folder, a.tracking_uri),
    "demo": lambda a: _command("demo").main(a.tracking_uri),
    "new": lambda a: _command("new").main(a.slot, a.name),
    "ui": lambda a: _command("ui").main(a.port, a.tracking_uri),
}


def _run(args: argparse.Namespace) -> int:
    if args.command in ("train", "sweep"):
        _no_repeated_keys(args.command, args.overrides)
        sigterm_as_ctrl_c()
    if args.command == "train" and args.multirun:
        raise ConfigError("zoo train -m: zoo runs many configs with `zoo sweep FILE`, where Ray Tune schedules them "
                          "and MLflow groups them; put the axes in the file's grid: (e.g. grid: {fdm: [at, add], "
                          "seed: [0, 1]})")
    return COMMANDS[args.command](args)


def _tool(tool_main, argv: list[str]) -> int:
    """`zoo data` and `zoo bench` print their own errors; a full disk ends them with the same line as the rest."""
    hush_logs()
    try:
        return tool_main(argv[1:])
    except Exception as err:
        line = _disk_full_line(err, argparse.Namespace(command=argv[0]))
        if line is None:
            raise
        print(f"zoo: error: {line}", file=sys.stderr)
        return 2


def _disk_full_line(err: Exception, args: argparse.Namespace) -> str | None:
    """A full disk is the user's to fix: one line naming it; the folder named when the error names no file is the
    store's (SQLite says only "database or disk is full")."""
    import contextlib
    from pathlib import Path

    from zoo.diskfull import full_disk, message

    if not full_disk(err)[0]:
        return None
    folder = Path.cwd()
    with contextlib.suppress(Exception):  # the line is what matters; the state folder, or this one, will do
        from zoo import state_root
        from zoo.store.uri import resolve_uri

        folder = state_root()
        uri = resolve_uri(getattr(args, "tracking_uri", None))
        if uri.startswith("sqlite:///"):
            folder = Path(uri[len("sqlite:///"):]).parent
    return message(err, args.command, folder, resumable=args.command in ("train", "sweep"))


if __name__ == "__main__":
    sys.exit(main())
