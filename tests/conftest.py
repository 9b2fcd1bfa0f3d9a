import json
import os
from pathlib import Path

import pytest
import torch

os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
os.environ.setdefault("ZOO_RECORD", "")  # the repository's record (results/) is the project's: a test sets its own
os.environ.setdefault("ZOO_ESTIMATE", "0")  # no dry run or sweep calibrates its time estimate (test_estimate.py does)
os.environ.setdefault("ZOO_CORES", "1")  # train.threads=0 shares one core: one torch thread per test process
torch.set_num_threads(1)  # tests are tiny; threads only add noise on 2 shared cores

# Each file's seconds in a whole `make test` (tests/file_seconds.json, from `--durations=0`): the two workers take
# files heaviest first (`--no-loadscope-reorder` keeps this order), so the files handed out last are short ones and
# neither worker waits long for the other at the end. A file not listed counts as light.
FILE_SECONDS = json.loads((Path(__file__).parent / "file_seconds.json").read_text())


def pytest_collection_modifyitems(items):
    items.sort(key=lambda item: -FILE_SECONDS.get(item.path.name, 0))  # stable: a file's tests keep their order


@pytest.fixture
def quick_umap(monkeypatch):
    """The UMAP figure's embedding as a 2-D PCA: umap-learn JIT-compiles for ~20 s of CPU in every process, which
    wiring tests need not pay. tests/test_metrics.py's slow UMAP test runs the real one."""
    import numpy as np

    def pca(z, *args, **kwargs):
        z = np.asarray(z, dtype=np.float32).reshape(len(z), -1)
        centred = z - z.mean(0)
        return centred @ np.linalg.svd(centred, full_matrices=False)[2][:2].T

    monkeypatch.setattr("zoo.metrics.umap.umap_embedding", pca)


@pytest.fixture
def tiny():
    """Compose the real config at the tiny scale with extra overrides."""
    from zoo.config import load_config

    return lambda *overrides: load_config(["scale=tiny", *overrides])


@pytest.fixture(scope="session")
def fake_store(tmp_path_factory):
    """One MLflow store for the tests that fill it with made-up sweeps (creating a store takes seconds)."""
    from zoo.store.backend import init_store

    uri = f"sqlite:///{tmp_path_factory.mktemp('fake_store') / 'mlflow.db'}"
    init_store(uri)
    return uri


@pytest.fixture
def fake_sweep(fake_store):
    """The shared store, with one sweep's parent and child runs as `zoo sweep` logs them and given final metrics.

    make(name, {"fdm=add seed=0": {"util/U_8": 1.0, ...}, ...}, report={...}, histories={run name: {key: [...]}})
    returns (uri, parent_id, {run name: run id}).
    """
    return lambda *args, **kwargs: make_sweep(fake_store, *args, **kwargs)


@pytest.fixture(scope="session")
def log_sweep():
    """make_sweep, for tests that fill a store of their own."""
    return make_sweep


def make_sweep(uri, name, trials, report=None, histories=None, figures=None, tags=None, search=None, spec=None):
    """Log one sweep into the store at `uri` as `zoo sweep` does; `tags`: extra tags per run name; `search`: the
    spec's search block; `spec`: the whole spec to log (a dict), instead of one made of name, report and search."""
    import dataclasses
    import json

    import mlflow

    from registry import typed_config
    from zoo.store.backend import init_store
    from zoo.store.runs import log_png
    from zoo.sweep.spec import SweepSpec

    client = mlflow.MlflowClient(uri)
    experiment = init_store(uri)
    spec = spec or dataclasses.asdict(typed_config(
        SweepSpec, {"name": name, "report": report or {}, **({"search": search} if search else {})}, "sweep"))
    parent = client.create_run(experiment, run_name=f"sweep {name}",
                               tags={"zoo.sweep": name, "zoo.role": "parent"}).info.run_id
    client.log_text(parent, json.dumps(spec), "sweep.json")
    ids = {}
    for i, (run_name, metrics) in enumerate(trials.items()):
        fdm = dict(p.split("=") for p in run_name.split()).get("fdm", "at")
        run = client.create_run(experiment, run_name=run_name, start_time=1_000 + i, tags={
            "mlflow.parentRunId": parent, "zoo.sweep": name, "zoo.role": "trial", "fdm": fdm,
            "seed": run_name.split("seed=")[-1] if "seed=" in run_name else "0", **(tags or {}).get(run_name, {})})
        ids[run_name] = run.info.run_id
        for key, value in metrics.items():
            client.log_metric(run.info.run_id, key, value, step=100)
        for key, values in (histories or {}).get(run_name, {}).items():
            for step, value in values:
                client.log_metric(run.info.run_id, key, value, step=step)
        for fig_name, png in (figures or {}).get(run_name, {}).items():
            log_png(client, run.info.run_id, fig_name, png)
        client.set_terminated(run.info.run_id, "FINISHED")
    client.set_terminated(parent, "FINISHED")
    return uri, parent, ids
