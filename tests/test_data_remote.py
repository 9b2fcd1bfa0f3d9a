"""Dataset folders behind a URI: copied once per node, keyed by content; bad URIs get one-line errors."""
import fsspec
import numpy as np
import pytest

from zoo.data import load_splits
from zoo.data.errors import DataError

SHAPES = {"source": "shapes", "episodes": 6, "length": 8, "image_size": 32, "windows": {"train": 8, "val": 4, "test": 4}}


@pytest.fixture
def remote(tmp_path, request):
    """A made store, uploaded to fsspec's in-memory filesystem (as it would sit on s3:// or gs://)."""
    made = load_splits(SHAPES, frames=4, seed=0, root=tmp_path / "maker").store
    fs = fsspec.filesystem("memory")
    root = f"/{request.node.name}/shapes"
    fs.put(f"{made.path}/", f"{root}/", recursive=True)
    yield made, f"memory://{root}", fs
    fs.rm(f"/{request.node.name}", recursive=True)


def test_store_uri_is_copied_once_and_reads_the_same(remote, tmp_path):
    made, uri, fs = remote
    cfg = {**SHAPES, "source": "store", "path": uri}
    a = load_splits(cfg, frames=4, seed=0, root=tmp_path / "node")
    assert a.store.content_hash == made.content_hash and "remote" in str(a.store.path)
    np.testing.assert_array_equal(a.store.episode(1)["frames"], made.episode(1)["frames"])
    fs.rm(f"{uri[len('memory://'):]}/frames.npy")  # a second load must not read the URI's files again
    b = load_splits(cfg, frames=4, seed=0, root=tmp_path / "node")
    assert b.store.path == a.store.path


def test_reader_folder_behind_a_uri(tmp_path):
    from PIL import Image

    fs = fsspec.filesystem("memory")
    rng = np.random.default_rng(0)
    for e in range(3):
        for t in range(6):
            img = Image.fromarray(rng.integers(0, 255, (32, 32, 3), dtype=np.uint8))
            with fs.open(f"/imgs/ep{e}/frame_{t}.png", "wb") as f:
                img.save(f, format="png")
    cfg = {"source": "images", "path": "memory:///imgs", "image_size": 32, "split": [1, 1, 1],
           "windows": {"train": 4, "val": 2, "test": 2}}
    splits = load_splits(cfg, frames=4, seed=0, root=tmp_path)
    assert splits.store.lengths.tolist() == [6, 6, 6]
    fs.rm("/imgs", recursive=True)


@pytest.mark.parametrize("path, problem", [
    ("memory:///no/such/folder", "no such folder"),
    ("nosuchproto://bucket/data", "install the fsspec package for that protocol"),
])
def test_bad_uris_name_the_problem(path, problem, tmp_path):
    with pytest.raises(DataError, match=problem) as err:
        load_splits({**SHAPES, "source": "store", "path": path}, frames=4, seed=0, root=tmp_path)
    assert "\n" not in str(err.value)


def test_a_uri_folder_that_is_no_store(tmp_path):
    fs = fsspec.filesystem("memory")
    fs.pipe("/notastore/readme.txt", b"hello")
    with pytest.raises(DataError, match="no manifest.json there"):
        load_splits({**SHAPES, "source": "store", "path": "memory:///notastore"}, frames=4, seed=0, root=tmp_path)
    fs.rm("/notastore", recursive=True)
