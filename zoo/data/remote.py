"""Dataset folders behind a URI (s3://, gs://, hf://, memory://, file://: any fsspec filesystem), copied once into
the node's own cache, so a worker without the driver's disk reads the same data.

A store folder (`zoo data make`) is keyed by its manifest's content hash, so two URIs of one dataset share a copy and
a changed dataset gets a new one. A reader's folder (videos, images, ...) is keyed by its URI and file listing (names,
sizes, modification times), like a local folder's import.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from pathlib import Path

from filelock import FileLock

from zoo.atomic import fsync_tree, replace
from zoo.data.errors import DataError, log

URI = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*://")


def is_uri(path: str | os.PathLike | None) -> bool:
    return path is not None and bool(URI.match(str(path)))


def _filesystem(uri: str):
    import fsspec

    try:
        return fsspec.core.url_to_fs(uri)
    except (ImportError, ValueError) as err:  # an unknown protocol, or its package (s3fs, gcsfs) is not installed
        raise DataError(f"data.path={uri}: {str(err).splitlines()[0]}; install the fsspec package for that "
                        "protocol (e.g. pip install s3fs) or copy the folder to a local path") from None


def localize(uri: str, cache: Path, store: bool) -> Path:
    """A local copy of the folder at `uri` under `cache` (made once, under a file lock; reused while it matches)."""
    fs, root = _filesystem(uri)
    try:
        if not fs.isdir(root):
            raise DataError(f"data.path={uri}: no such folder (or not a folder); check the URI and its credentials")
        if store:
            manifest = json.loads(fs.cat_file(f"{root.rstrip('/')}/manifest.json"))
            key = manifest["content_hash"][:16]
        else:
            listing = sorted((p, d.get("size"), str(d.get("mtime") or d.get("LastModified") or ""))
                             for p, d in fs.find(root, detail=True).items())
            key = hashlib.sha256(json.dumps([uri, listing], default=str).encode()).hexdigest()[:16]
    except FileNotFoundError:
        raise DataError(f"data.path={uri}: no manifest.json there; a data.source=store folder is made by "
                        "`zoo data make`") from None
    except (OSError, ValueError, KeyError) as err:
        raise DataError(f"data.path={uri}: cannot read it ({type(err).__name__}: {str(err).splitlines()[0]})") from None
    name = Path(root.rstrip("/")).name or "data"
    out = Path(cache) / "remote" / f"{name}-{key}"
    out.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(f"{out}.lock"):
        if out.is_dir():
            return out
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        log.info("data: copying %s to %s (once per node)", uri, out)
        try:
            fs.get(f"{root.rstrip('/')}/", f"{tmp}/", recursive=True)
            fsync_tree(tmp)  # whole on disk before the rename makes it the cached copy
            replace(tmp, out)
        except (OSError, ValueError) as err:
            raise DataError(f"data.path={uri}: copying it failed ({type(err).__name__}: "
                            f"{str(err).splitlines()[0]}); check the URI, its credentials and free disk") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return out
