"""The record: `zoo export` and `zoo import` carry a sweep between stores whole, and `zoo results` reads the
project's record (`results/`) with or without a store."""
import dataclasses
import json
import shutil

import mlflow
import pytest
import yaml

from zoo.cli import main as zoo
from zoo.store.backend import init_store

TRIALS = {"fdm=add seed=0": {"util/U_8": 1.0, "probe/mse": 0.5}, "fdm=add seed=1": {"util/U_8": 3.0, "probe/mse": 0.3},
          "fdm=at seed=0": {"util/U_8": 5.0, "probe/mse": 0.2}, "fdm=at seed=1": {"util/U_8": 7.0, "probe/mse": 0.1}}
REPORT = {"table": "utilization", "metrics": ["util/U@8", "probe/mse"], "claims": ["at > add on util/U@8"]}
HISTORIES = {n: {"val/rec_loss": [(10, 2.0), (20, 1.5), (30, float("nan"))], "train/loss": [(5, 3.25), (15, 1e-7)]}
             for n in TRIALS}


def _store(path) -> str:
    return f"sqlite:///{path / 'mlflow.db'}"


def _runs(uri) -> list:
    client = mlflow.MlflowClient(uri)
    return client.search_runs([e.experiment_id for e in client.search_experiments()], max_results=1000)


def _sweep_with_pretrain(log_sweep, uri, name="t_record"):
    """A sweep as `zoo sweep` logs one with a pretrain stage: the pretrain child with its config.yaml and a figure,
    trials with params, a dataset input and curves, one failed; the parent names its best trial."""
    import numpy as np

    from zoo.metrics.spectrum import spectrum_figure
    from zoo.store.runs import log_dataset, log_png

    _, parent, ids = log_sweep(uri, name, TRIALS, REPORT, HISTORIES)
    client = mlflow.MlflowClient(uri)
    pretrain = client.create_run(client.get_run(parent).info.experiment_id, run_name="pretrain", start_time=500, tags={
        "mlflow.parentRunId": parent, "zoo.sweep": name, "zoo.role": "pretrain", "zoo.pretrain_key": "k"}).info.run_id
    client.log_metric(pretrain, "train/loss", 0.75, step=4, timestamp=1234)
    client.log_text(pretrain, "train:\n  steps: 4\n", "config.yaml")
    log_png(client, pretrain, "spectrum", spectrum_figure({"lam": np.random.default_rng(0).normal(size=(20, 4))}))
    client.set_terminated(pretrain, "FINISHED", end_time=900)
    for run_name, run_id in ids.items():
        client.log_param(run_id, "train.init_from", f"runs:/{pretrain}")
        client.log_text(run_id, f"name: {run_name}\n", "config.yaml")
        log_dataset(client, run_id, "world", "d" * 40, "/data/world")
    client.set_terminated(ids["fdm=add seed=1"], "FAILED")
    client.set_tag(parent, "zoo.best_run_id", ids["fdm=at seed=1"])
    client.set_tag(parent, "mlflow.source.git.commit", "c" * 40)
    return parent, pretrain, ids


@pytest.fixture(scope="module")
def exported(tmp_path_factory, log_sweep):
    """(the original store, its parent, pretrain and trial ids, the export folder)."""
    home = tmp_path_factory.mktemp("record")
    uri = _store(home / "original")
    init_store(uri)
    parent, pretrain, ids = _sweep_with_pretrain(log_sweep, uri)
    folder = home / "export"
    assert zoo(["export", parent, "--tracking-uri", uri, "--out", str(folder)]) == 0
    return uri, parent, pretrain, ids, folder


def _table(capsys, uri, target="t_record") -> str:
    capsys.readouterr()
    assert zoo(["table", target, "--tracking-uri", uri]) == 0
    return capsys.readouterr().out


def test_an_imported_sweep_gives_the_same_table_report_and_grouping(exported, tmp_path, capsys):
    uri, parent, pretrain, ids, folder = exported
    new = _store(tmp_path)
    assert zoo(["import", str(folder), "--tracking-uri", new]) == 0
    assert "imported sweep t_record" in capsys.readouterr().out
    assert _table(capsys, new) == _table(capsys, uri)

    client, original = mlflow.MlflowClient(new), mlflow.MlflowClient(uri)
    [imported] = [r for r in _runs(new) if r.data.tags.get("zoo.role") == "parent"]
    assert imported.info.run_id != parent and imported.data.tags["zoo.source_run_id"] == parent
    children = [r for r in _runs(new) if r.data.tags.get("mlflow.parentRunId") == imported.info.run_id]
    assert sorted(r.data.tags["zoo.source_run_id"] for r in children) == sorted([pretrain, *ids.values()])
    by_source = {r.data.tags["zoo.source_run_id"]: r for r in children}
    assert imported.data.tags["zoo.best_run_id"] == by_source[ids["fdm=at seed=1"]].info.run_id
    back = {**{r.info.run_id: source for source, r in by_source.items()}, imported.info.run_id: parent}
    for source, run in by_source.items():
        before = original.get_run(source)
        tags = {k: back.get(v, v) for k, v in run.data.tags.items() if k.split(".")[-1] not in
                ("source_run_id", "export", "imported")}
        assert tags == before.data.tags  # what the UI groups and filters on, the saved view's tags among them
        assert (run.info.status, run.info.start_time, run.info.end_time, run.info.run_name) == \
               (before.info.status, before.info.start_time, before.info.end_time, before.info.run_name)
        assert run.data.params == before.data.params and run.data.metrics.keys() == before.data.metrics.keys()
        for key in before.data.metrics:
            points = [(m.step, m.timestamp, repr(m.value)) for m in original.get_metric_history(source, key)]
            assert [(m.step, m.timestamp, repr(m.value)) for m in client.get_metric_history(run.info.run_id, key)] \
                == points
    trial = by_source[ids["fdm=at seed=0"]]
    assert [d.dataset.digest for d in trial.inputs.dataset_inputs] == ["d" * 36]

    pages = []
    for store in (uri, new):
        assert zoo(["report", "t_record", "--tracking-uri", store, "--out", str(tmp_path / "r.html")]) == 0
        pages.append((tmp_path / "r.html").read_text().replace(store, "STORE"))
    assert pages[0] == pages[1] and "spectrum" in pages[0]

    again = tmp_path / "again"  # exported from the import: the same files, original ids and all
    assert zoo(["export", "t_record", "--tracking-uri", new, "--out", str(again)]) == 0
    assert (again / "export.json").read_text() == (folder / "export.json").read_text()


def test_importing_twice_or_into_the_original_store_adds_no_run(exported, tmp_path, capsys):
    uri, _, _, ids, folder = exported
    new = _store(tmp_path)
    assert zoo(["import", str(folder), "--tracking-uri", new]) == 0
    count = len(_runs(new))
    capsys.readouterr()
    for store in (new, uri):
        before = len(_runs(store))
        assert zoo(["import", str(folder), "--tracking-uri", store]) == 0
        out = capsys.readouterr().out.strip().splitlines()
        assert len(out) == 1 and "is already in" in out[0] and "nothing imported" in out[0]
        assert len(_runs(store)) == before
    assert count == 1 + 1 + len(ids)


def test_a_killed_import_is_finished_by_the_next(exported, tmp_path, capsys):
    """A run not marked zoo.imported was cut short: the next import deletes it and makes it again."""
    _, _, _, ids, folder = exported
    new = _store(tmp_path)
    assert zoo(["import", str(folder), "--tracking-uri", new]) == 0
    client = mlflow.MlflowClient(new)
    cut = next(r for r in _runs(new) if r.data.tags.get("zoo.source_run_id") == ids["fdm=at seed=0"])
    client.delete_tag(cut.info.run_id, "zoo.imported")
    capsys.readouterr()
    assert zoo(["import", str(folder), "--tracking-uri", new]) == 0
    assert "1 runs" in capsys.readouterr().out
    again = [r for r in _runs(new) if r.data.tags.get("zoo.source_run_id") == ids["fdm=at seed=0"]]
    assert len(again) == 1 and again[0].info.run_id != cut.info.run_id and len(_runs(new)) == 2 + len(ids)


def _truncate(folder):
    csv = next(folder.glob("runs/*/metrics.csv"))
    csv.write_bytes(csv.read_bytes()[:-7])


def _newer(folder):
    head = json.loads((folder / "export.json").read_text())
    (folder / "export.json").write_text(json.dumps({**head, "version": head["version"] + 1}))


def _manifest_cut(folder):
    path = folder / "export.json"
    path.write_text(path.read_text()[:200])


def _not_an_export(folder):
    (folder / "export.json").unlink()


@pytest.mark.parametrize("tamper, message", [
    (_truncate, r"metrics\.csv has \d+ bytes, the export wrote \d+ \(truncated or edited\)"),
    (_newer, r"is format version 2, newer than this zoo reads \(1\): update zoo"),
    (_manifest_cut, r"export\.json is not valid JSON \(truncated\?\)"),
    (_not_an_export, r"is not a zoo export \(it has no export\.json\)"),
])
def test_a_tampered_export_is_one_line_and_writes_nothing(exported, tmp_path, capfd, tamper, message):
    folder = tmp_path / "export"
    shutil.copytree(exported[4], folder)
    tamper(folder)
    target = tmp_path / "store"
    assert zoo(["import", str(folder), "--tracking-uri", _store(target)]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("zoo: error: "), err
    assert __import__("re").search(message, err[0]), err[0]
    assert not target.exists()  # not even an empty store


def test_results_reads_the_record_alone_and_the_record_with_its_store_the_same(log_sweep, tmp_path, monkeypatch,
                                                                                 capfd):
    """A fresh clone has results/ and no mlruns/: RESULTS.md is the same page as on the machine that holds the store
    (a run in both is one run) and as on a store the record was imported into."""
    import dataclasses as dc

    from zoo.sweep.spec import load

    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    monkeypatch.delenv("ZOO_RECORD")  # the record at its default place, results/ under the project
    uri = _store(tmp_path / "mlruns")
    init_store(uri)
    spec = {**dc.asdict(load("fdm_conditioning", ["grid.fdm=[add,at]", "grid.seed=[0,1]"])), "report": REPORT}
    _, parent, _ = log_sweep(uri, "fdm_conditioning", TRIALS, spec=spec)
    assert zoo(["export", "fdm_conditioning", "--tracking-uri", uri]) == 0
    assert (tmp_path / "results" / f"fdm_conditioning-{parent[:8]}" / "export.json").is_file()

    pages = {}
    for where, store in [("both", uri), ("record", _store(tmp_path / "none")), ("imported", _store(tmp_path / "b"))]:
        if where == "imported":
            assert zoo(["import", str(tmp_path / "results"), "--tracking-uri", store]) == 0
        out = tmp_path / f"{where}.md"
        assert zoo(["results", "fdm_conditioning", "--tracking-uri", store, "--out", str(out)]) == 0
        pages[where] = out.read_text()
    assert pages["record"] == pages["both"] == pages["imported"]
    assert "from the record `results/`, whose newest run ended" in pages["record"]
    assert f"Run: parent `{parent}`" in pages["record"] and "not in the record or the store yet" not in pages["record"]
    assert not (tmp_path / "none").exists()  # the record alone: no store made, no copy logged
    capfd.readouterr()


PARTS_FILE = """name: parts_demo
description: two rows, run in parts
base: {scale: tiny}
grid: {fdm: [at, adaln], seed: [0, 1, 2]}
report: {claims: ["at > adaln on util/U@15"]}
"""


@pytest.mark.parametrize("same_code", [True, False])
def test_parts_from_the_record_are_judged_by_their_exported_code(log_sweep, tmp_path, monkeypatch, same_code):
    """Two parts of one table at commits this clone's git does not have: their code.json decides."""
    from zoo.sweep.spec import load

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    monkeypatch.setenv("ZOO_RECORD", str(tmp_path / "record"))
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "parts_demo.yaml").write_text(PARTS_FILE)
    uri = _store(tmp_path / "parts")
    client = mlflow.MlflowClient(uri)
    for commit, fdm in [("a" * 40, "at"), ("b" * 40, "adaln")]:
        spec = dataclasses.asdict(load("parts_demo", [f"name=demo_{fdm}", f"grid.fdm=[{fdm}]"]))
        trials = {f"fdm={fdm} seed={s}": {"util/U_1": 50.0 + s, "util/U_15": (40.0 if fdm == "at" else 30.0) + s}
                  for s in range(3)}  # U@1: the family's primary metric, which the guard asks first
        _, parent, _ = log_sweep(uri, f"demo_{fdm}", trials, spec=spec)
        client.set_tag(parent, "zoo.command", f"zoo sweep parts_demo name=demo_{fdm} grid.fdm=[{fdm}]")
        client.set_tag(parent, "mlflow.source.git.commit", commit)
        files = {"zoo/train.py": "1", "zoo/conf/config.yaml": "2" if same_code or fdm == "at" else "3"}
        client.log_text(parent, json.dumps({"commit": commit, "files": files}), "code.json")
        assert zoo(["export", parent, "--tracking-uri", uri, "--out", str(tmp_path / "record" / fdm)]) == 0
    out = tmp_path / "RESULTS.md"
    assert zoo(["results", "parts_demo", "--tracking-uri", _store(tmp_path / "none"), "--out", str(out)]) == 0
    text = out.read_text()
    assert "Assembled from 2 parts" in text
    if same_code:
        assert "Judged as one run" in text and "| at > adaln on util/U@15 | **holds** |" in text
    else:
        assert "whose code differs from" in text and "zoo/conf/config.yaml" in text


def test_the_code_fingerprint_names_what_git_names():
    from zoo.sweep.parts import code_changes, code_fingerprint, fingerprint_changes

    for old, new in [("HEAD~3", "HEAD"), ("HEAD~12", "HEAD~2")]:
        assert fingerprint_changes(code_fingerprint(old), code_fingerprint(new)) == code_changes(old, new)
    assert code_fingerprint("f" * 40) is None


@pytest.mark.slow
def test_a_real_sweep_with_a_pretrain_stage_round_trips(tmp_path, monkeypatch, capsys):
    """End to end: a tiny sweep trained with its pretrain stage, exported, imported into a fresh store."""
    from zoo.sweep.run import run

    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "home"))
    few = ["train.steps=4", "train.val_every=2", "train.ckpt_every=2"]
    sweep = tmp_path / "t_trip.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "t_trip", "base": {"preset": "act_lam", "scale": "tiny", "overrides": ["eval.metrics=[util]", *few]},
        "pretrain": {"overrides": ["eval.metrics=[probe]", *few], "freeze": ["adapter", "idm"]},
        "grid": {"fdm": ["add", "at"]}}))
    uri, new = _store(tmp_path / "a"), _store(tmp_path / "b")
    assert run(str(sweep), tracking_uri=uri, max_concurrent=1) == 0  # one worker process runs both trials
    folder = tmp_path / "export"
    assert zoo(["export", "t_trip", "--tracking-uri", uri, "--out", str(folder)]) == 0
    assert zoo(["import", str(folder), "--tracking-uri", new]) == 0
    assert _table(capsys, new, "t_trip") == _table(capsys, uri, "t_trip")
    roles = sorted(r.data.tags.get("zoo.role") for r in _runs(new))
    assert roles == ["parent", "pretrain", "trial", "trial"]
    assert (folder / "runs").is_dir() and not list(folder.glob("runs/*/artifacts/checkpoint"))
    head = json.loads((folder / "export.json").read_text())
    print(json.dumps({"export_mb": sum(f["bytes"] for f in head["files"].values()) / 1e6, "runs": len(head["runs"])}))
