"""The package as a library: its state folder, the sweep lookup, and a wheel installed outside the checkout."""
import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from registry import ConfigError
from zoo import SHIPPED_SWEEPS, state_root
from zoo.sweep.spec import find
from zoo.tracking import default_uri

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
    assert find("fdm_conditioning") == Path("sweeps") / "fdm_conditioning.yaml"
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
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", str(wheel)],
                   check=True, timeout=300)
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
    assert "finished at step 2" in zoo("train", "scale=tiny", "train.steps=2", "train.val_every=1",
                                       "eval.metrics=[probe]")
    assert (work / "mlruns" / "mlflow.db").is_file() and (work / ".cache" / "runs").is_dir()
    assert not list(site.glob("mlruns")) and not list(site.glob(".cache"))  # nothing written into the install

    # A user's own IDM and its config, from the project folder: no edit to the installed package.
    (work / "my_idm.py").write_text(PLUGIN)
    (work / "conf" / "idm").mkdir(parents=True)
    (work / "conf" / "idm" / "my_idm.yaml").write_text("name: my_idm\nhidden: 8\n")
    (work / "sweeps").mkdir()
    (work / "sweeps" / "my_sweep.yaml").write_text(
        "name: my_sweep\nbase: {preset: act_lam, scale: tiny, overrides: ['eval.metrics=[probe]', train.steps=2, "
        "train.val_every=1, train.ckpt_every=2]}\ngrid: {idm: [aq, my_idm]}\n")
    env["ZOO_PLUGINS"] = "my_idm"
    assert "A mean-pooled MLP on the state difference" in zoo("list", "idm")
    zoo("sweep", "my_sweep")
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{work / 'mlruns' / 'mlflow.db'}")
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()], "tags.`zoo.sweep` = 'my_sweep'")
    trials = {r.data.tags.get("idm"): r for r in runs if r.data.tags.get("zoo.role") == "trial"}
    assert set(trials) == {"aq", "my_idm"} and all(r.info.status == "FINISHED" for r in trials.values())
    assert trials["my_idm"].data.params["idm.hidden"] == "8" and "probe/mse" in trials["my_idm"].data.metrics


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
