"""The zoo's own MLflow tags and the roles of its runs."""
from enum import StrEnum


class Tag:
    """The zoo's own MLflow tags, named once (filters: `tag_filter`)."""

    ROLE = "zoo.role"  # a Role
    SWEEP = "zoo.sweep"  # the sweep's name, on its parent and children
    ERROR = "zoo.error"  # why a run failed or was interrupted, and the command that continues it
    COMMAND = "zoo.command"  # the command line that reproduces the run or sweep
    OVERRIDES = "zoo.overrides"  # zoo train's overrides, as JSON
    SPEC_HASH = "zoo.spec_hash"  # a sweep file's content hash, on its parent
    CONFIG_HASH = "zoo.config_hash"  # a trial's resolved config hash
    TRIAL_ID = "zoo.trial_id"  # Tune's trial id: a resumed sweep reopens the same child run
    PRETRAIN_KEY = "zoo.pretrain_key"  # the pretrain stage's config key: a later sweep reuses the run
    RUN_DIR = "zoo.run_dir"  # where the run's checkpoints are
    DEVICE = "zoo.device"  # what it trained on
    DATASET = "zoo.dataset"  # a sweep trial's dataset (name, digest, source), logged as an MLflow dataset input
    NODE_IP = "zoo.node_ip"  # the Ray node it ran on
    GPU_IDS = "zoo.gpu_ids"  # the GPUs Ray gave it
    CUDA_VISIBLE_DEVICES = "zoo.cuda_visible_devices"
    BASE_PRESET = "zoo.base_preset"  # a run that overrides a preset's slots: the preset, and what changed
    CHANGED = "zoo.changed"
    STOPPED_EARLY = "zoo.stopped_early"  # a trial ASHA stopped
    BEST_TRIAL = "zoo.best_trial"  # on a sweep's parent: its best trial so far on its search or first report metric
    BEST_RUN = "zoo.best_run_id"
    BEST_VALUE = "zoo.best"  # zoo.best.<key>: the best trial's sampled value of each searched key
    PLUGINS = "zoo.plugins"  # the plugin modules the run loaded (ZOO_PLUGINS, entry points), comma-separated
    PLUGINS_HASH = "zoo.plugins_hash"  # one hash of their sources, logged as plugins/<module>.py
    GRID = "grid"  # grid.<axis>: a grid trial's value of each axis as its name spells it (named values too)
    PARENT = "mlflow.parentRunId"  # MLflow's own: a sweep's children
    SOURCE_RUN = "zoo.source_run_id"  # an imported run: its id in the store it was exported from (zoo/record)
    EXPORT = "zoo.export"  # an imported run: the exported sweep's original parent id (one import's runs)
    IMPORTED = "zoo.imported"  # set last when a run's import is complete; a run without it is a killed import's


class Role(StrEnum):
    """A run's `zoo.role` tag. A member equals its stored string, so tags read back compare as they are; write
    `.value`, so MLflow is handed a plain str."""

    PARENT = "parent"  # a sweep
    TRIAL = "trial"  # one of its grid points or samples
    PRETRAIN = "pretrain"  # a sweep's shared pretraining stage
    RESULTS = "results"  # zoo results' copy of RESULTS.md


def tag_filter(tags: dict[str, str], status: str | None = None) -> str:
    """An MLflow search filter for runs with every one of these tags (and this status)."""
    parts = [f"tags.`{key}` = '{value}'" for key, value in tags.items()]
    return " and ".join(parts + ([f"attributes.status = '{status}'"] if status else []))
