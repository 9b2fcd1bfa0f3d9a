"""One composition per distinct config in a process (zoo/config.py `composed`): what it hands out is what a fresh
Hydra composition gives, a copy, and a YAML edited since is composed again."""
import os

from omegaconf import OmegaConf

from zoo.config import load_config
from zoo.sweep.spec import _search_probe, base_overrides, load_trials, trials


def test_trials_that_share_a_composition_equal_their_own_composition():
    spec, configs = load_trials("fdm_conditioning", ["grid.fdm=[add,at]", "grid.seed=[0,2]"])
    for trial, cfg in zip(trials(spec), configs, strict=True):
        own = load_config(base_overrides(spec) + trial.overrides + _search_probe(spec))
        assert cfg.seed == trial.params["seed"]
        assert OmegaConf.to_container(cfg) == OmegaConf.to_container(own), trial.name


def test_a_handed_out_config_is_a_copy():
    first = load_config(["preset=act_lam", "scale=tiny"])
    first.train.lr = 123.0
    assert load_config(["preset=act_lam", "scale=tiny"]).train.lr != 123.0


def test_a_yaml_changed_since_is_composed_again(tmp_path, monkeypatch):
    monkeypatch.setenv("ZOO_PROJECT", str(tmp_path))
    option = tmp_path / "conf" / "idm" / "wide_idm.yaml"
    option.parent.mkdir(parents=True)
    option.write_text("# @package idm\nname: deepconv\nhead_hidden: 16\n")
    assert load_config(["scale=tiny", "idm=wide_idm"]).idm.head_hidden == 16
    option.write_text("# @package idm\nname: deepconv\nhead_hidden: 24\n")
    os.utime(option, ns=(option.stat().st_atime_ns, option.stat().st_mtime_ns + 10**9))  # a coarse clock's same tick
    assert load_config(["scale=tiny", "idm=wide_idm"]).idm.head_hidden == 24
