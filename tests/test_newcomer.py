"""Issue 44, a newcomer's first ten minutes: help without arguments, `zoo list` of presets and sweeps with parameter
counts, a plain path as --tracking-uri, `zoo new` scaffolds that train, plugins loaded wherever a model is built
and recorded in the run, and `zoo demo` learning."""
import os
import subprocess
import sys
from pathlib import Path

import mlflow
import pandas as pd
import pytest

from registry import closest
from zoo.cli import _parser, main
from zoo.demo import learned_lines
from zoo.listing import listing
from zoo.store.uri import resolve_uri

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("command", sorted(_parser()[1]))
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_every_subcommands_help_needs_no_argument(command, flag, capsys):
    try:
        code = main([command, flag])
    except SystemExit as exited:
        code = exited.code
    assert code in (0, None), capsys.readouterr().err
    assert "usage" in capsys.readouterr().out.lower()


def test_sweep_help_names_the_sweeps(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["sweep", "--help"])
    assert exited.value.code == 0 and "--dry-run" in capsys.readouterr().out


def test_a_plain_path_as_tracking_uri_is_that_sqlite_store(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    db = f"sqlite:///{tmp_path.resolve() / 'mlruns' / 'mlflow.db'}"
    assert resolve_uri("mlruns") == resolve_uri("mlruns/mlflow.db") == resolve_uri(str(tmp_path / "mlruns")) == db
    assert resolve_uri(f"file://{tmp_path}/mlruns") == db
    assert resolve_uri("http://127.0.0.1:5000") == "http://127.0.0.1:5000"


def test_a_name_that_extends_a_component_suggests_it():
    assert closest("aq_idm", ["aq", "pool_idm", "mlp", "deepconv"]).startswith("did you mean 'aq'?")
    assert closest("deepconf", ["aq", "deepconv"]).startswith("did you mean 'deepconv'?")


def test_zoo_list_presets_sweeps_and_a_slots_parameter_counts(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    presets = listing("presets", "tiny")
    assert "act_lam" in presets["presets"] and not presets["components"] and not presets["metrics"]
    assert {"demo", "fdm_conditioning"} <= set(listing("sweeps")["sweeps"])
    fdms = listing("fdm", "cpu")["components"]["fdm"]
    assert all(isinstance(entry["params"], int) and entry["params"] > 0 for entry in fdms.values()), fdms


def _zoo(args, cwd, env, timeout=300):
    out = subprocess.run([sys.executable, "-m", "zoo.cli", *args], cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=timeout, check=False)
    assert out.returncode == 0, f"zoo {' '.join(args)}:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def test_a_scaffolded_idm_trains_evaluates_and_is_recorded(tmp_path):
    """`zoo new idm NAME` in a project folder, ZOO_HOME elsewhere: train and eval find it (eval in a fresh process
    that only has the stored config), and the run records the plugin's source and hash."""
    project, home = tmp_path / "project", tmp_path / "home"
    project.mkdir()
    env = {**{k: v for k, v in os.environ.items() if k not in ("ZOO_PLUGINS", "ZOO_PROJECT")},
           "PYTHONPATH": str(REPO), "ZOO_HOME": str(home)}
    _zoo(["new", "idm", "pool_idm"], project, env)
    assert (project / "pool_idm.py").is_file() and (project / "conf" / "idm" / "pool_idm.yaml").is_file()
    env["ZOO_PLUGINS"] = "pool_idm"
    out = _zoo(["train", "idm=pool_idm", "scale=tiny", "train.steps=2", "train.val_every=1", "seed=3",
                "eval.metrics=[probe]", "--tracking-uri", str(home / "mlruns")], project, env)
    assert "finished at step 2" in out and not (project / "mlruns").exists() and (home / "mlruns" / "mlflow.db").is_file()
    client = mlflow.MlflowClient(f"sqlite:///{home / 'mlruns' / 'mlflow.db'}")
    (run,) = client.search_runs([e.experiment_id for e in client.search_experiments()])
    tags = run.data.tags
    assert tags["idm"] == "pool_idm" and tags["preset"] == "act_lam" and tags["zoo.changed"] == "idm=pool_idm"
    assert tags["seed"] == "3" and tags["zoo.plugins"] == "pool_idm" and len(tags["zoo.plugins_hash"]) == 16
    assert Path(tags["zoo.run_dir"]).is_relative_to(home)
    stored = client.download_artifacts(run.info.run_id, "plugins/pool_idm.py", str(tmp_path))
    assert Path(stored).read_text() == (project / "pool_idm.py").read_text()
    assert "probe/mse" in _zoo(["eval", run.info.run_id, "--metrics", "probe", "--tracking-uri",
                                str(home / "mlruns" / "mlflow.db")], project, env)


def test_the_demo_says_whether_each_trial_learned():
    runs = pd.DataFrame({"name": ["idm=mlp seed=0", "idm=aq seed=0"], "probe/r2": [0.9, 0.05],
                         "probe/r2_random_idm": [-0.1, 0.0]})
    ok, lines = learned_lines(runs)
    assert not ok and "learned" in lines[0] and "at chance" in lines[1]
    assert learned_lines(runs.iloc[:1])[0]


@pytest.mark.slow
def test_zoo_demo_learns(tmp_path):
    """The demo as a newcomer runs it: every row beats its random-IDM reference (zoo demo exits 1 otherwise)."""
    env = {**{k: v for k, v in os.environ.items() if k not in ("ZOO_PLUGINS", "ZOO_PROJECT", "MLFLOW_TRACKING_URI")},
           "PYTHONPATH": str(REPO), "ZOO_HOME": str(tmp_path)}
    out = _zoo(["demo"], tmp_path, env, timeout=900)
    assert "learned" in out and "at chance" not in out and "zoo ui" in out


def test_zoo_table_compares_runs_by_id(tmp_path, monkeypatch, capsys):
    """Two `zoo train` runs side by side: one row each (their names, told apart by id when equal)."""
    from zoo.store.backend import init_store

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    client = mlflow.MlflowClient(uri)
    experiment = init_store(uri)
    ids = []
    for r2 in (0.5, 0.9):
        run = client.create_run(experiment, run_name="act_lam seed=0")
        client.log_metric(run.info.run_id, "probe/r2", r2)
        client.log_metric(run.info.run_id, "probe/r2_random_idm", 0.1)
        client.log_metric(run.info.run_id, "util/U_1", 10 * r2)
        ids.append(run.info.run_id)
    assert main(["table", *ids, "--tracking-uri", str(tmp_path / "mlruns")]) == 0
    out = capsys.readouterr().out
    assert "probe/r2_random_idm (ref)" in out and f"({ids[1][:8]})" in out and "**0.900**" in out
    assert main(["table", ids[0], "nope", "--tracking-uri", str(tmp_path / "mlruns")]) == 2
    assert "'nope' is not a run id" in capsys.readouterr().err
