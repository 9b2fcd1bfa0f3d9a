"""`zoo data make shapes|pusht|videos|images|episodes|lerobot ...` and `zoo data info DIR`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from zoo.data.errors import DataError
from zoo.data.world import VARIANTS

KNOBS = ("distractors", "texture", "color_drift", "flicker", "jitter")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="zoo data", description="make or inspect episode datasets")
    sub = p.add_subparsers(dest="command", required=True)
    make = sub.add_parser("make", help="generate (shapes, pusht) or import (videos, images, episodes, lerobot)")
    make.add_argument("source", choices=["shapes", "pusht", "videos", "images", "episodes", "lerobot"])
    make.add_argument("--out", required=True, type=Path, help="the dataset directory to create")
    make.add_argument("--episodes", type=int, default=300, help="episodes to generate (default 300)")
    make.add_argument("--length", type=int, default=32, help="frames per generated episode (default 32)")
    make.add_argument("--image-size", type=int, default=64, help="square frame size (default 64)")
    make.add_argument("--seed", type=int, default=0)
    make.add_argument("--name", help="dataset name (default: the source, e.g. shapes-nuisance)")
    make.add_argument("--force", action="store_true", help="replace --out if it exists")
    world = make.add_argument_group("shapes world")
    world.add_argument("--variant", default="clean", choices=list(VARIANTS))
    world.add_argument("--action-mode", default="continuous", choices=["continuous", "discrete"])
    for knob in KNOBS:
        world.add_argument(f"--{knob.replace('_', '-')}", type=int if knob == "distractors" else float,
                           help="nuisance knob (default: the variant's)")
    read = make.add_argument_group("readers")
    read.add_argument("--src", help="input folder (videos, images, episodes, lerobot)")
    read.add_argument("--crop", default="center", choices=["center", "resize"])
    read.add_argument("--every", type=int, default=1, help="videos: keep every k-th frame")
    read.add_argument("--cut", type=int, help="cut longer episodes into episodes of this many frames")
    read.add_argument("--limit", type=int, help="read at most this many episodes")
    read.add_argument("--camera", help="lerobot: which camera feature")
    info = sub.add_parser("info", help="describe a dataset directory")
    info.add_argument("dir", type=Path)
    info.add_argument("--no-verify", action="store_true", help="skip re-hashing the files")
    return p


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "info":
            from zoo.data.store import open_store

            store = open_store(args.dir, verify=not args.no_verify)
            print(store.info())
            if not args.no_verify:
                print("  verified    every file matches the manifest")
            return 0
        from zoo.data.sources import data_config, generate_store, ingest_store

        default_name = args.source + (f"-{args.variant}" if args.source == "shapes" and args.variant != "clean" else "")
        node = {"name": args.name or default_name, "source": args.source, "seed": args.seed,
                "episodes": args.episodes, "length": args.length, "image_size": args.image_size,
                "variant": args.variant, "action_mode": args.action_mode,
                "knobs": {k: getattr(args, k) for k in KNOBS}, "path": args.src, "crop": args.crop,
                "every": args.every, "cut": args.cut, "limit": args.limit, "camera": args.camera}
        cfg = data_config(node)
        if args.source in ("shapes", "pusht"):
            store = generate_store(cfg, args.out, progress=True, overwrite=args.force)
        else:
            if not args.src:
                raise DataError(f"zoo data make {args.source} needs --src FOLDER (the input to import)")
            store = ingest_store(cfg, args.out, progress=True, overwrite=args.force)
        print(store.info())
        return 0
    except (DataError, ValueError) as err:  # ValueError: a config mistake (registry.ConfigError)
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
