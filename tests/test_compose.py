"""One composition per distinct config in a process (zoo/config.py `composed`): what it hands out is what a fresh
Hydra composition gives, a copy, and a YAML edited since is composed again."""
import dataclasses
import os

from omegaconf import OmegaConf

from zoo.config import load_config
from zoo.sweep.spec import _search_probe, base_overrides, load_trials, trials


def test_trials_that_share_a_composition_equal_their_own_composition():
    spec, configs = load_trials("fdm_conditioning", ["grid.fdm=[add,at]", "grid.seed=[0,2]"])
    for trial, run in zip(trials(spec), configs, strict=True):
        own = load_config(base_overrides(spec) + trial.overrides + _search_probe(spec))
        assert run.seed == trial.params["seed"]
        assert OmegaConf.to_container(run.yaml) == OmegaConf.to_container(own.yaml), trial.name
        assert dataclasses.replace(run, yaml=None) == dataclasses.replace(own, yaml=None), trial.name  # typed alike


def test_a_handed_out_config_is_a_copy():
    first = load_config(["preset=act_lam", "scale=tiny"])
    first.yaml.train.lr = 123.0
    assert load_config(["preset=act_lam", "scale=tiny"]).yaml.train.lr != 123.0


def test_a_yaml_changed_since_is_composed_again(tmp_path, monkeypatch):
    monkeypatch.setenv("ZOO_PROJECT", str(tmp_path))
    option = tmp_path / "conf" / "idm" / "wide_idm.yaml"
    option.parent.mkdir(parents=True)
    option.write_text("# @package idm\nname: deepconv\nhead_hidden: 16\n")
    assert load_config(["scale=tiny", "idm=wide_idm"]).parts["idm"].config.head_hidden == 16
    option.write_text("# @package idm\nname: deepconv\nhead_hidden: 24\n")
    os.utime(option, ns=(option.stat().st_atime_ns, option.stat().st_mtime_ns + 10**9))  # a coarse clock's same tick
    assert load_config(["scale=tiny", "idm=wide_idm"]).parts["idm"].config.head_hidden == 24


def test_a_run_is_typed_once_at_the_door_and_never_again(tmp_path, monkeypatch):
    """load_config types the whole run (train, loss, dims, data, the model's parts, the eval families); training and
    evaluating it read the typed parts and type nothing again."""
    import registry
    from zoo.train import train

    run = load_config(["scale=tiny", "train.steps=2", "train.val_every=2", "eval.metrics=[probe,util,rollout]",
                       f"train.run_dir={tmp_path / 'run'}"])
    typed = []
    schema = registry._schema  # every typed_config call, however it was imported, builds its schema here
    monkeypatch.setattr(registry, "_schema", lambda cls: typed.append(cls.__name__) or schema(cls))
    result = train(run, progress=False)
    assert result.step == 2 and "probe/r2" in result.metrics
    assert typed == [], f"typed again after load_config: {typed}"


def test_a_checkpoint_stored_before_a_key_existed_loads_with_todays_default():
    """A stored config (a checkpoint's) predating a train or eval key takes today's value at its scale for it; its
    model, dims and data stay its own."""
    from zoo.config import stored_config

    run = load_config(["scale=tiny", "idm=deepconv", "train.lr=0.002"])
    old = OmegaConf.to_container(run.yaml)
    del old["train"]["schedule"], old["eval"]["planning"]
    back = stored_config(old)
    assert back.train.schedule == run.train.schedule and back.train.lr == 0.002
    assert back.eval.families["planning"] == run.eval.families["planning"]
    assert back.parts == run.parts and back.dims == run.dims and back.data == run.data
