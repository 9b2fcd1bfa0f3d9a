"""The Tune objects a sweep file becomes: per-trial resources, the param space (a grid, or a search space for
Optuna), and the TuneConfig with its searcher and scheduler. Built in --dry-run too, without starting Ray."""
from __future__ import annotations

from registry import ConfigError
from zoo import project_root, state_root
from zoo.store.names import search_name
from zoo.sweep.spec import SweepSpec, base_overrides, repeat_seed, search_seeds, trial_count, trial_steps, trials


def trial_resources(spec: SweepSpec, max_concurrent: int) -> tuple[dict, str]:
    """Per-trial resources from what the cluster has; an explicit GPU request without GPUs fails up front."""
    import ray

    gpus = ray.cluster_resources().get("GPU", 0)
    want = spec.resources.gpu
    if want != "auto" and float(want) > 0 and gpus == 0:
        raise ConfigError(f"sweep.resources.gpu={want} but the Ray cluster has no GPUs: use gpu: auto (GPU when "
                          "present, else CPU)")
    if want == "auto":
        if gpus == 0:
            print("[sweep] no GPUs in the cluster: trials run on CPU", flush=True)
            want = 0
        else:
            want = min(1.0, gpus / max_concurrent)
    return {"cpu": spec.resources.cpu, "gpu": float(want)}, ("cuda" if float(want) > 0 else "cpu")


def _param_space(spec: SweepSpec, extra: list[str], threads: float, device: str) -> dict:
    from ray import tune

    base = base_overrides(spec) + extra
    space = {"threads": threads, "device": device, "home": str(state_root()), "project": str(project_root())}
    if spec.search is None:
        points = [{"name": t.name, "overrides": base + t.overrides} for t in trials(spec)]
        space["trial"] = tune.grid_search(points)
        return space
    space["overrides"] = base
    space["search"] = {k: _distribution(p) for k, p in spec.search.space.items()}
    space["seeds"] = search_seeds(spec)
    return space


def _distribution(p):
    """A sweep file's search parameter as Tune's (int bounds inclusive, as the file states them)."""
    from ray import tune

    if p.type == "choice":
        return tune.choice(p.values)
    if p.type == "logint":
        return tune.lograndint(int(p.low), int(p.high) + 1)
    if p.type == "int":
        return tune.qrandint(int(p.low), int(p.high), int(p.q)) if p.q else tune.randint(int(p.low), int(p.high) + 1)
    if p.type == "loguniform":
        return tune.loguniform(p.low, p.high)
    return tune.quniform(p.low, p.high, p.q) if p.q else tune.uniform(p.low, p.high)


def _sampler(name: str, seed: int):
    import optuna

    return {"tpe": optuna.samplers.TPESampler, "random": optuna.samplers.RandomSampler,
            "cmaes": optuna.samplers.CmaEsSampler, "gp": optuna.samplers.GPSampler,
            "qmc": optuna.samplers.QMCSampler}[name](seed=seed)


def trial_name(config: dict) -> str:
    if "trial" in config:
        return config["trial"]["name"]
    seed = repeat_seed(config)
    return search_name(config.get("search", {})) + ("" if seed is None else f" seed={seed}")


def tune_objects(spec: SweepSpec, concurrency: int, extra: list[str], threads: float, device: str):
    """The param space and TuneConfig that `run` hands to Tune; built in --dry-run too, without starting Ray."""
    return _param_space(spec, extra, threads, device), _tune_config(spec, concurrency)


def _tune_config(spec: SweepSpec, concurrency: int):
    from ray import tune

    if spec.search is None:
        # reuse_actors: a slot's worker process (torch, zoo and the config already imported) runs its next trial
        return tune.TuneConfig(max_concurrent_trials=concurrency, trial_name_creator=lambda t: trial_name(t.config),
                               trial_dirname_creator=lambda t: f"trial_{t.trial_id}", reuse_actors=True)
    import optuna
    from ray.tune.search.optuna import OptunaSearch

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "new study created" line per sweep

    class FinalMetricOptuna(OptunaSearch):
        """Our search metrics (probe, util) come with a trial's final result; intermediate ones carry losses."""

        def on_trial_result(self, trial_id, result):
            if all(m in result for m in ([self.metric] if isinstance(self.metric, str) else self.metric)):
                super().on_trial_result(trial_id, result)

    s = spec.search
    scheduler = None
    if s.scheduler is not None:
        from ray.tune.schedulers import ASHAScheduler

        scheduler = ASHAScheduler(metric=s.scheduler.metric, mode=s.scheduler.mode, time_attr="zoo_step",
                                  max_t=trial_steps(spec), grace_period=s.scheduler.grace_period,
                                  reduction_factor=s.scheduler.reduction_factor)
    metrics, modes = (list(x) for x in zip(*s.objectives))
    if len(metrics) == 1:
        metrics, modes = metrics[0], modes[0]
    searcher = FinalMetricOptuna(metric=metrics, mode=modes, sampler=_sampler(s.sampler, s.seed))
    seeds = search_seeds(spec)
    if seeds:  # each point once per seed, in a row; Optuna is told the mean over the seeds
        from ray.tune.search import Repeater

        searcher = Repeater(searcher, repeat=len(seeds), set_index=True)
    return tune.TuneConfig(search_alg=searcher, scheduler=scheduler,
                           num_samples=trial_count(spec), max_concurrent_trials=concurrency, reuse_actors=True,
                           trial_name_creator=lambda t: trial_name(t.config),
                           trial_dirname_creator=lambda t: f"trial_{t.trial_id}")
