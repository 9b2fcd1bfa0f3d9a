"""The bad-input corpus: every case exits 2 with one line that names the offending key or file, no traceback, and
leaves nothing behind (no RUNNING run, no sweep state file, no run folder)."""
import json
import socket
from pathlib import Path

import mlflow
import pytest
import yaml

from zoo.cli import main

BASE = {"preset": "act_lam", "scale": "tiny", "data": "shapes", "overrides": ["eval.metrics=[util]", "train.steps=4"]}


def sweep_file(**body):
    """A sweep file's text: a valid tiny sweep with `body` merged in (a key set to None is removed)."""
    spec = {"name": "t_bad", "base": dict(BASE), "grid": {"seed": [0]}, **body}
    return yaml.safe_dump({k: v for k, v in spec.items() if v is not None})


S = "{tmp}/s.yaml"  # where a case's sweep file is written
TRAIN = ["train", "scale=tiny"]
CASES = [
    # zoo train: Hydra conventions and config typos
    ("multirun comma", TRAIN + ["fdm=at,add"], None, "grid: {fdm: [at, add]}"),
    ("multirun range", TRAIN + ["seed=range(3)"], None, "grid: {seed: [0, 1, 2]}"),
    ("multirun glob", TRAIN + ["seed=glob(*)"], None, "zoo sweep"),
    ("unknown component", TRAIN + ["fdm=att"], None, "unknown fdm 'att': did you mean 'at'"),
    ("unknown preset", TRAIN + ["preset=act_lamm"], None, "unknown preset 'act_lamm'"),
    ("unknown scale", ["train", "scale=huge"], None, "unknown scale 'huge'"),
    ("unknown data", TRAIN + ["data=shape"], None, "unknown data 'shape'"),
    ("unknown key", TRAIN + ["train.lrr=1"], None, "unknown config key 'train.lrr': did you mean 'lr'"),
    ("unknown top key", TRAIN + ["sed=1"], None, "unknown config key 'sed'"),
    ("component key", TRAIN + ["idm.hiden=3"], None, "idm.hiden"),
    ("not key=value", TRAIN + ["train.lr"], None, "override 'train.lr' is not key=value"),
    ("unclosed list", TRAIN + ["train.steps=[1,2"], None, "train.steps=[1,2"),
    ("append existing", TRAIN + ["+train.lr=1"], None, "train.lr"),
    ("delete missing", TRAIN + ["~nothing"], None, "nothing"),
    ("lr not a number", TRAIN + ["train.lr=abc"], None, "train.lr"),
    ("lr zero", TRAIN + ["train.lr=0"], None, "train.lr=0"),
    ("lr nan", TRAIN + ["train.lr=nan"], None, "train.lr=nan"),
    ("lr inf", TRAIN + ["train.lr=inf"], None, "train.lr=inf"),
    ("batch zero", TRAIN + ["train.batch_size=0"], None, "train.batch_size=0"),
    ("batch text", TRAIN + ["train.batch_size=abc"], None, "train.batch_size"),
    ("steps negative", TRAIN + ["train.steps=-5"], None, "train.steps=-5"),
    ("steps zero", TRAIN + ["train.steps=0"], None, "train.steps=0"),
    ("steps list", TRAIN + ["train.steps=[abc]"], None, "train.steps"),
    ("val every zero", TRAIN + ["train.val_every=0"], None, "train.val_every=0"),
    ("ckpt every zero", TRAIN + ["train.ckpt_every=0"], None, "train.ckpt_every=0"),
    ("grad clip negative", TRAIN + ["train.grad_clip=-1"], None, "train.grad_clip=-1"),
    ("betas", TRAIN + ["train.betas=[1,2]"], None, "train.betas"),
    ("schedule", TRAIN + ["train.schedule=linear"], None, "train.schedule=linear: one of constant, cosine"),
    ("seed text", TRAIN + ["seed=abc"], None, "seed='abc'"),
    ("seed float", TRAIN + ["seed=1.5"], None, "seed=1.5"),
    ("device", TRAIN + ["device=tpu"], None, "device='tpu'"),
    ("freeze part", TRAIN + ["train.freeze=[idmm]"], None, "train.freeze: unknown part 'idmm'"),
    ("negative loss weight", TRAIN + ["loss.lambda_v=-1"], None, "loss.lambda_v"),
    ("metric family", TRAIN + ["eval.metrics=[prob]"], None, "unknown metric family 'prob': did you mean 'probe'"),
    ("family config", TRAIN + ["eval.probe.method=lasso"], None, "eval.probe.method='lasso'"),
    ("family horizons", TRAIN + ["eval.util.horizons=[0]"], None, "horizons"),
    ("planning task", TRAIN + ["eval.metrics=[planning]", "eval.planning.tasks=[reach]"], None, "reach"),
    ("init from missing", TRAIN + ["train.init_from={tmp}/nowhere", "train.init_parts=[idm]"], None, "nowhere"),
    ("cfg mode", TRAIN + ["--cfg", "hydra"], None, "--cfg"),
    # zoo sweep: files
    ("sweep not found", ["sweep", "fdm_conditionin"], None, "did you mean 'fdm_conditioning'"),
    ("sweep is a directory", ["sweep", "{tmp}"], None, "is a directory"),
    ("sweep is a list", ["sweep", S], "- a\n- b\n", "not a list"),
    ("sweep duplicate key", ["sweep", S], "name: a\nname: b\n", "duplicate key name"),
    ("sweep bad yaml", ["sweep", S], "name: [a\n", "not valid YAML"),
    ("sweep override unquoted item", ["sweep", S, "base.overrides=[eval.metrics=[probe],train.steps=4]"], sweep_file(),
     "quote an item"),
    ("sweep binary", ["sweep", S], b"\xff\xfe\x00name", "s.yaml"),
    ("sweep no name", ["sweep", S], sweep_file(name=None), "sweep.name is missing"),
    ("sweep typo key", ["sweep", S], sweep_file(gird={"seed": [0]}), "sweep.gird"),
    ("sweep empty axis", ["sweep", S], sweep_file(grid={"seed": []}), "sweep.grid.seed is empty"),
    ("sweep duplicate values", ["sweep", S], sweep_file(grid={"seed": [0, 0]}), "sweep.grid.seed lists 0 twice"),
    ("sweep value type", ["sweep", S], sweep_file(grid={"train.steps": ["abc"]}), "train.steps"),
    ("sweep unknown grid key", ["sweep", S], sweep_file(grid={"fdm.depht": [1]}), "depht"),
    ("sweep unknown component", ["sweep", S], sweep_file(grid={"fdm": ["add", "atx"]}), "unknown fdm 'atx'"),
    ("sweep negative weight", ["sweep", S], sweep_file(grid={"loss.lambda_v": [-1.0]}), "loss.lambda_v"),
    ("sweep max_concurrent 0", ["sweep", S], sweep_file(max_concurrent=0), "max_concurrent"),
    ("cli max-concurrent 0", ["sweep", S, "--max-concurrent", "0"], sweep_file(), "--max-concurrent 0"),
    ("cli max-concurrent -1", ["sweep", S, "--max-concurrent", "-1"], sweep_file(), "--max-concurrent -1"),
    ("sweep gpu", ["sweep", S], sweep_file(resources={"cpu": 1, "gpu": "lots"}), "sweep.resources.gpu"),
    ("sweep pretrain part", ["sweep", S], sweep_file(pretrain={"freeze": ["idmm"]}), "idmm"),
    ("sweep base preset", ["sweep", S], sweep_file(base={**BASE, "preset": "nope"}), "unknown preset 'nope'"),
    ("sweep report metric", ["sweep", S], sweep_file(report={"metrics": ["probe/mse"]}), "'probe/mse'"),
    ("sweep override typo", ["sweep", S, "base.scal=tiny"], sweep_file(), "base.scal"),
    ("sweep resume nothing", ["sweep", S, "--resume"], sweep_file(), "has no earlier run"),
    # zoo sweep: search
    ("search and grid", ["sweep", S], sweep_file(grid={"fdm": ["at"]}, search={
        "space": {"loss.lambda_g": {"type": "uniform", "low": 0.1, "high": 0.2}}}), "combine only on a seed axis"),
    ("seed searched and repeated", ["sweep", S], sweep_file(search={
        "space": {"seed": {"type": "choice", "values": [0]}}}), "seed is both a grid axis"),
    ("search num_samples", ["sweep", S], sweep_file(grid=None, search={
        "metric": "val/rec_loss", "num_samples": 0, "space": {"seed": {"type": "choice", "values": [0]}}}),
     "num_samples=0"),
    ("search empty space", ["sweep", S], sweep_file(grid=None, search={"space": {}}), "search.space is empty"),
    ("search type", ["sweep", S], sweep_file(grid=None, search={"space": {"loss.lambda_g": {"type": "normal"}}}),
     "type='normal'"),
    ("search range", ["sweep", S], sweep_file(grid=None, search={
        "space": {"loss.lambda_g": {"type": "uniform", "low": 1, "high": 0}}}), "needs low < high"),
    ("search metric unlogged", ["sweep", S], sweep_file(grid=None, search={
        "metric": "probe/mse", "space": {"loss.lambda_g": {"type": "uniform", "low": 0, "high": 1}}}),
     "search.metric='probe/mse': no trial reports it"),
    ("asha grace", ["sweep", S], sweep_file(grid=None, search={
        "metric": "val/rec_loss", "space": {"loss.lambda_g": {"type": "uniform", "low": 0, "high": 1}},
        "scheduler": {"metric": "val/rec_loss", "grace_period": 500}}), "grace_period=500"),
    ("asha metric", ["sweep", S], sweep_file(grid=None, search={
        "metric": "val/rec_loss", "space": {"loss.lambda_g": {"type": "uniform", "low": 0, "high": 1}},
        "scheduler": {"metric": "util/U@1", "grace_period": 1}}), "not logged at each validation"),
    # data
    ("manifest without fields", TRAIN + ["data=episodes", "data.source=store", "data.path={tmp}/store"],
     "manifest", "lacks fields"),
    ("data folder missing", TRAIN + ["data=episodes", "data.path={tmp}/none"], None, "none"),
    ("store not a database", TRAIN, "brokendb", "cannot be opened"),
    # other commands
    ("list slot", ["list", "idmm"], None, "unknown slot 'idmm'"),
    ("eval target", ["eval", "{tmp}/nowhere"], None, "nowhere"),
    ("eval metric", ["eval", "{tmp}/nowhere", "--metrics", "prob"], None, "did you mean 'probe'"),
    ("plan target", ["plan", "{tmp}/nowhere"], None, "nowhere"),
    ("plan episodes", ["plan", "x", "--episodes", "0"], None, "--episodes"),
    ("table unknown sweep", ["table", "no_such_sweep"], None, "no MLflow store at"),
    ("ui port range", ["ui", "--port", "70000"], None, "port '70000'"),
    ("ui port negative", ["ui", "--port", "-1"], None, "port '-1'"),
    ("ui port in use", ["ui", "--port", "{port}"], None, "is in use"),
    ("unknown command", ["trian"], None, "invalid choice: 'trian'"),
    # a newcomer's first tries
    ("sweep without a file", ["sweep"], None, "give a sweep file or name"),
    ("sweep without a file, a flag", ["sweep", "--dry-run"], None, "give a sweep file or name"),
    ("train multirun flag", ["train", "-m", "fdm=at,add"], None, "zoo train -m: zoo runs many configs with `zoo sweep"),
    ("train key twice", TRAIN + ["seed=1", "seed=2"], None, "'seed' is set twice"),
    ("sweep key twice", ["sweep", S, "grid.seed=[0]", "grid.seed=[1]"], sweep_file(), "'grid.seed' is set twice"),
    ("results without a store", ["results"], None, "no MLflow store at"),
    ("export without a store", ["export", "fdm_conditioning"], None, "no MLflow store at"),
    ("import a folder that is not an export", ["import", "{tmp}"], None, "is not a zoo export (it has no export.json)"),
    ("import a missing folder", ["import", "{tmp}/nope"], None, "nope: no such folder"),
    # issue 44: a newcomer's trial
    ("component that extends a name", TRAIN + ["idm=aq_idm"], None, "unknown idm 'aq_idm': did you mean 'aq'?"),
    ("component not loaded says how plugins load", TRAIN + ["idm=pool_idm"], None, "ZOO_PLUGINS="),
    ("registered name not loaded says how plugins load", TRAIN + ["idm=pool_idm"], "plugin yaml", "ZOO_PLUGINS="),
    ("grid axis not a list", ["sweep", S], sweep_file(grid={"idm": "aq"}), "a list, write [aq]"),
    ("grid override not a list", ["sweep", S, "grid.idm=mlp,aq"], sweep_file(), "a list, write [mlp, aq]"),
    ("base key typo lists base's keys", ["sweep", S, "base.scle=tiny"], sweep_file(),
     "Key 'scle' not in 'Base' (valid keys: preset, scale, data, overrides)"),
    ("list something unknown", ["list", "preset"], None, "did you mean 'presets'?"),
    ("tracking uri an MLflow file store", TRAIN + ["--tracking-uri", "{tmp}/fs"], "file store", "is an MLflow file store"),
    ("new: no template", ["new", "idmm", "x"], None, "did you mean 'idm'?"),
    ("new: not a module name", ["new", "idm", "my-idm"], None, "a Python module name"),
    ("new: a shipped name", ["new", "idm", "aq"], None, "zoo already has a idm 'aq'"),
    # clusters: a tracking server that does not answer, a storage folder that cannot be written, data behind a URI
    ("server down train", TRAIN + ["--tracking-uri", "http://127.0.0.1:{dead}"], None, "does not answer"),
    ("server down sweep", ["sweep", S, "--tracking-uri", "http://127.0.0.1:{dead}"], sweep_file(), "does not answer"),
    ("server down table", ["table", "x", "--tracking-uri", "http://127.0.0.1:{dead}"], None, "does not answer"),
    ("storage unwritable", ["sweep", S, "--storage-path", "/proc/zoo"], sweep_file(), "--storage-path /proc/zoo"),
    ("data uri missing", TRAIN + ["data=episodes", "data.source=store", "data.path=memory:///no/store"], None,
     "data.path=memory:///no/store: no such folder"),
    ("data uri protocol", TRAIN + ["data=episodes", "data.source=store", "data.path=nosuch://b/store"], None,
     "install the fsspec package"),
]


@pytest.mark.parametrize("argv,content,expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_leaves_nothing(argv, content, expected, tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    if content == "brokendb":
        (tmp_path / "mlruns").mkdir()
        (tmp_path / "mlruns" / "mlflow.db").write_bytes(b"this is not sqlite" * 100)
    elif content == "manifest":
        (tmp_path / "store").mkdir()
        (tmp_path / "store" / "manifest.json").write_text(json.dumps({"format": "zoo-episodes/1", "name": "x"}))
    elif content == "plugin yaml":  # conf/idm/pool_idm.yaml but no ZOO_PLUGINS: the YAML is found, the class not
        (tmp_path / "conf" / "idm").mkdir(parents=True)
        (tmp_path / "conf" / "idm" / "pool_idm.yaml").write_text("# @package idm\nname: pool_idm\n")
    elif content == "file store":  # what `mlflow ui` without a backend leaves
        (tmp_path / "fs" / "0").mkdir(parents=True)
        (tmp_path / "fs" / "0" / "meta.yaml").write_text("name: Default\n")
    elif content is not None:
        (tmp_path / "s.yaml").write_bytes(content if isinstance(content, bytes) else content.encode())
    before = set(tmp_path.rglob("*"))
    with socket.socket() as closed:  # a port nothing listens on
        closed.bind(("127.0.0.1", 0))
        dead = closed.getsockname()[1]
    fill = lambda text: (text.replace("{tmp}", str(tmp_path)).replace("{port}", str(busy.getsockname()[1]))
                         .replace("{dead}", str(dead)))
    expected = fill(expected)
    try:
        code = main([fill(a) for a in argv])
    except SystemExit as exited:  # argparse's errors exit
        code = exited.code
    finally:
        busy.close()
    out, err = capfd.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, f"exit {code}\n{out[-1500:]}\n{err[-3000:]}"
    assert len(lines) == 1 and lines[0].startswith("zoo: error:"), err[-3000:]
    assert "Traceback" not in out + err
    assert expected in lines[0], lines[0]
    # nothing left behind: no run, no sweep state, no checkpoint folder
    created = {p.relative_to(tmp_path).as_posix() for p in set(tmp_path.rglob("*")) - before}
    assert not [p for p in created if p.startswith((".cache/ray/", ".cache/runs/", ".cache/pretrain/"))], created
    db = tmp_path / "mlruns" / "mlflow.db"
    if argv[0] in ("table", "results", "report", "export", "import") and content is None:
        assert not db.exists(), "a command that reads a store created one"
    if db.exists() and content != "brokendb":
        client = mlflow.MlflowClient(f"sqlite:///{db}")
        experiments = [e.experiment_id for e in client.search_experiments()]
        assert not client.search_runs(experiments), "a run was created"


def test_the_corpus_is_large():
    assert len(CASES) >= 60


@pytest.mark.parametrize("point", ["write_before_rename", "checkpoint_before_latest"])
def test_a_full_disk_is_one_line_naming_it(point, tmp_path, monkeypatch, capfd):
    """Any writer's ENOSPC (injected at a ZOO_FAULT point): exit 2, one line naming the folder and its disk, the
    traceback in the log file the line names; the run it cut short is not left RUNNING."""
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    monkeypatch.setenv("ZOO_FAULT", f"{point}:enospc")
    monkeypatch.chdir(tmp_path)
    code = main(TRAIN + ["train.steps=4", "train.ckpt_every=2", "eval.metrics=[util]"])
    out, err = capfd.readouterr()
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("train:")]  # not its progress
    assert code == 2, f"exit {code}\n{out[-1500:]}\n{err[-3000:]}"
    assert len(lines) == 1 and "Traceback" not in out + err, err[-3000:]
    assert lines[0].startswith(f"zoo: error: no space left on {tmp_path}/.cache/"), lines[0]  # data, cache or run dir
    assert "free space and run with --resume; details in " in lines[0], lines[0]
    assert "Traceback" in Path(lines[0].rsplit("details in ", 1)[1]).read_text()
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}")
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()])
    assert all(r.info.status != "RUNNING" for r in runs), [r.info.status for r in runs]
