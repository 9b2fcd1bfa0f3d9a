"""The package as a library: its state folder, the sweep lookup, a wheel installed outside the checkout, and
`make setup` where pip has no local wheels."""
import json
import os
import re
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from registry import ConfigError
from zoo import SHIPPED_SWEEPS, state_root
from zoo.store.uri import default_uri
from zoo.sweep.spec import find

REPO = Path(__file__).resolve().parent.parent


def test_state_root_is_zoo_home_else_the_project_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("ZOO_HOME", raising=False)
    project = tmp_path / "project"
    (project / "src" / "deep").mkdir(parents=True)
    (project / "pyproject.toml").write_text("")
    monkeypatch.chdir(project / "src" / "deep")
    assert state_root() == project.resolve()
    assert default_uri() == f"sqlite:///{project.resolve() / 'mlruns' / 'mlflow.db'}"
    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "home"))
    assert state_root() == (tmp_path / "home").resolve()
    monkeypatch.setenv("ZOO_HOME", str(tmp_path / "lib" / "site-packages" / "x"))
    with pytest.raises(ConfigError, match="inside an installed package: .*set ZOO_HOME"):
        state_root()


def test_a_users_sweep_file_comes_before_the_shipped_one(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert find("fdm_conditioning") == SHIPPED_SWEEPS / "fdm_conditioning.yaml"
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "fdm_conditioning.yaml").write_text("name: mine\n")
    assert find("fdm_conditioning") == tmp_path.resolve() / "sweeps" / "fdm_conditioning.yaml"
    with pytest.raises(ConfigError, match="did you mean 'fdm_conditioning'"):
        find("fdm_conditionin")


@pytest.mark.slow
def test_wheel_installed_in_a_fresh_venv_runs_outside_the_checkout(tmp_path):
    dist, env_dir, work = tmp_path / "dist", tmp_path / "venv", tmp_path / "work"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist),
                    str(REPO)], check=True, timeout=300)
    wheel = next(dist.glob("lam_zoo-*.whl"))
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    # Without PYTHONPATH: a checkout on it (with its lam_zoo.egg-info) makes pip think lam-zoo is installed already
    clean = {k: v for k, v in os.environ.items() if k not in ("ZOO_HOME", "PYTHONPATH")}
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", str(wheel)],
                   check=True, timeout=300, env=clean)
    # The dependencies come from this environment (no downloads in a test); zoo itself only from the wheel.
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("ZOO_HOME", "PYTHONPATH")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env['PATH']}"

    def zoo(*args):
        out = subprocess.run([str(env_dir / "bin" / "zoo"), *args], check=False, cwd=work, env=env, capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0, f"zoo {' '.join(args)}:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
        return out.stdout

    where = subprocess.run([str(python), "-c", "import zoo, registry; print(zoo.__file__, registry.__file__)"],
                           cwd=work, env=env, capture_output=True, text=True, check=True).stdout
    assert all(Path(p).is_relative_to(site) for p in where.split()), where
    assert "probe" in zoo("list", "metrics")
    assert "tune: grid search" in zoo("sweep", "fdm_conditioning", "--dry-run")

    # A user's own IDMs and their configs, from the project folder: no edit to the installed package. One written by
    # hand, one scaffolded by `zoo new`.
    (work / "my_idm.py").write_text(PLUGIN)
    (work / "conf" / "idm").mkdir(parents=True)
    (work / "conf" / "idm" / "my_idm.yaml").write_text("name: my_idm\nhidden: 8\n")
    assert "conf/idm/pool_idm.yaml" in zoo("new", "idm", "pool_idm")
    env["ZOO_PLUGINS"] = "my_idm,pool_idm"
    listed = zoo("list", "idm")
    assert "A mean-pooled MLP on the state difference" in listed and "pool_idm" in listed
    # train, eval and plan on the scaffolded IDM, each process building it from the stored config; the state goes
    # to the project folder (no ZOO_HOME), nothing into the install
    trained = zoo("train", "idm=pool_idm", "scale=tiny", "train.steps=2", "train.val_every=1", "eval.metrics=[probe]")
    assert "finished at step 2" in trained
    assert (work / "mlruns" / "mlflow.db").is_file() and (work / ".cache" / "runs").is_dir()
    run_id = re.search(r"run ([0-9a-f]{32}) finished", trained).group(1)
    assert "probe/mse" in zoo("eval", run_id, "--metrics", "probe")
    assert "planning/" in zoo("plan", run_id, "--task", "shapes-reach", "--episodes", "1")
    assert not list(site.glob("mlruns")) and not list(site.glob(".cache"))

    # A sweep of the three IDMs with the state elsewhere (ZOO_HOME) and the plugins from work/
    home = tmp_path / "home"
    env["ZOO_HOME"] = str(home)
    (work / "sweeps").mkdir()
    (work / "sweeps" / "my_sweep.yaml").write_text(
        "name: my_sweep\nbase: {preset: act_lam, scale: tiny, overrides: ['eval.metrics=[probe]', train.steps=2, "
        "train.val_every=1, train.ckpt_every=2]}\ngrid: {idm: [aq, my_idm, pool_idm]}\n")
    zoo("sweep", "my_sweep", "--max-concurrent", "1")  # one worker process builds all three IDMs
    assert (home / "mlruns" / "mlflow.db").is_file()  # the state went to ZOO_HOME, the plugins came from work/
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{home / 'mlruns' / 'mlflow.db'}")
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()], "tags.`zoo.sweep` = 'my_sweep'")
    trials = {r.data.tags.get("idm"): r for r in runs if r.data.tags.get("zoo.role") == "trial"}
    assert set(trials) == {"aq", "my_idm", "pool_idm"} and all(r.info.status == "FINISHED" for r in trials.values())
    assert trials["my_idm"].data.params["idm.hidden"] == "8" and "probe/mse" in trials["my_idm"].data.metrics
    assert trials["pool_idm"].data.tags["zoo.plugins"] == "my_idm,pool_idm"
    assert Path(trials["pool_idm"].data.tags["zoo.run_dir"]).is_relative_to(home)


PLUGIN = """
import dataclasses

from torch import nn

from registry import IDMS


@dataclasses.dataclass
class MyIDMConfig:
    hidden: int = 16


@IDMS.register("my_idm", config=MyIDMConfig)
class MyIDM(nn.Module):
    \"\"\"A mean-pooled MLP on the state difference.\"\"\"

    def __init__(self, cfg, dims):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dims.state, cfg.hidden), nn.GELU(), nn.Linear(cfg.hidden, dims.latent))

    def forward(self, s_prev, s_next):
        return self.net((s_next - s_prev).mean(dim=2))
"""


def _simple_index(wheels: Path, root: Path) -> Path:
    """A PEP 503 index of a folder of wheels: PyTorch's CPU index, played locally."""
    for wheel in wheels.glob("*.whl"):
        project = re.sub(r"[-_.]+", "-", wheel.name.split("-")[0]).lower()
        (root / project).mkdir(parents=True, exist_ok=True)
        (root / project / "index.html").write_text(f'<a href="{wheel.as_uri()}">{wheel.name}</a>\n')
    return root


@pytest.mark.slow
def test_make_setup_on_a_pip_without_local_wheels_installs_the_cpu_build_of_torch(tmp_path):
    """`make setup` as on a machine whose pip knows only PyPI and PyTorch's CPU index: torch is the +cpu build and
    no CUDA package comes in (PyPI's torch would bring ~15 nvidia-* packages). The CPU index is played by a local
    one holding the CPU wheel this machine's pip finds; everything else comes from PyPI."""
    wheels = tmp_path / "wheels"
    got = subprocess.run([sys.executable, "-m", "pip", "download", "-q", "-d", str(wheels), "torch==2.13.0"],
                         check=False, capture_output=True, text=True, timeout=600)
    if got.returncode != 0 or not list(wheels.glob("torch-2.13.0+cpu-*.whl")):
        pytest.skip("this machine's pip has no CPU wheel of torch 2.13.0 to play PyTorch's CPU index with")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_") and k not in ("ZOO_HOME", "PYTHONPATH")}
    env["PIP_CONFIG_FILE"] = os.devnull  # no local wheel folder, mirror or constraint: PyPI only
    # No bytecode for the throwaway venv: compiling every dependency's .py files is ~60 s of CPU that checks nothing
    # here. (PIP_COMPILE=0, not PIP_NO_COMPILE=1, which pip reads as compile=1.)
    env["PIP_COMPILE"] = "0"
    if subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", "-d", str(tmp_path / "probe"),
                       "six"], check=False, env=env, capture_output=True, timeout=120).returncode != 0:
        pytest.skip("PyPI is not reachable from here: this test installs from it")
    index = _simple_index(wheels, tmp_path / "simple")
    env_dir = tmp_path / "venv"
    # WARM_JIT=0: the JIT cache is no part of what is installed from where (~40 s of CPU that checks nothing here)
    out = subprocess.run(["make", "-C", str(REPO), "setup", f"VENV={env_dir}", f"TORCH_INDEX={index.as_uri()}",
                          "WARM_JIT=0"],
                         check=False, env=env, capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    python = str(env_dir / "bin" / "python")
    version = subprocess.run([python, "-c", "import torch; print(torch.__version__)"], capture_output=True, text=True,
                             check=True).stdout.strip()
    assert version == "2.13.0+cpu"
    listed = subprocess.run([python, "-m", "pip", "list", "--format", "json"], capture_output=True, text=True,
                            check=True, env=env).stdout
    cuda = [p["name"] for p in json.loads(listed) if p["name"].lower().startswith(("nvidia", "triton", "cuda"))]
    assert not cuda, f"CUDA packages installed: {cuda}"
    assert subprocess.run([python, "-m", "pip", "check"], check=False, env=env, capture_output=True).returncode == 0
    assert "lam-zoo" in subprocess.run([str(env_dir / "bin" / "zoo"), "--version"], capture_output=True, text=True,
                                       check=True).stdout
