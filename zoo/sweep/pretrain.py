"""A sweep's pretrain stage: trained once per resolved config as a Ray task, cached in the store, and loaded by
every trial from its run's checkpoint artifact."""
from __future__ import annotations

import os
import time

from registry import ConfigError
from zoo import cache_dir, project_root, state_root
from zoo.config import composed, finish, load_config
from zoo.faults import fault
from zoo.store.tags import Role, Tag, tag_filter
from zoo.store.uri import store_id
from zoo.sweep.spec import SweepSpec, base_overrides
from zoo.sweep.worker import gpu_tags, node_ip, worker_device


def pretrain_stage(spec: SweepSpec, parent_id: str, uri: str, resources: dict, device: str, slots: int) -> list[str]:
    """Train the shared stage once per resolved config, return the overrides every trial adds.

    It runs as a Ray task with the resources of the `slots` trials it holds up (one GPU when the cluster has GPUs),
    on whichever node Ray picks; it logs
    its own child run and checkpoint artifact, and is cached in the store: a FINISHED pretrain run with the same
    config key is reused. Trials fetch its checkpoint by run id, so no node needs another's disk."""
    import ray

    from zoo.train import run_key

    run = load_config(base_overrides(spec) + spec.pretrain.overrides)
    key = f"{run_key(run)}-{run.train.steps}steps"  # run_key leaves steps out (for --resume)
    run_id = cached_pretrain(uri, key)
    if run_id:
        print(f"[sweep] reusing the pretrained stage: run {run_id}", flush=True)
    else:
        print(f"[sweep] pretraining {run.preset} once, as a Ray task on {device}", flush=True)
        # a killed task (a preempted node) is retried as trials are; it resumes from its node's last checkpoint
        cpus = min(resources["cpu"] * slots, max(1.0, max(n.get("CPU", 0) for n in _alive_nodes())))
        gpus = min(1.0, resources["gpu"] * slots)
        task = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=spec.max_failures,
                          retry_exceptions=False)(pretrain_task)
        job = {"overrides": base_overrides(spec) + list(spec.pretrain.overrides), "parent_id": parent_id,
               "sweep": spec.name, "uri": uri, "home": str(state_root()), "project": str(project_root()), "key": key, "device": device,
               "threads": max(1, int(cpus))}
        try:
            run_id, note = ray.get(with_progress(task.remote(job), uri, parent_id, run.train.steps))
        except ray.exceptions.RayError as err:
            cause = getattr(err, "cause", None) or err
            raise ConfigError(f"the pretrain stage failed: {str(cause).strip().splitlines()[-1]}; its run is a "
                              f"child of {parent_id} (zoo ui), `zoo sweep {spec.name} --resume` continues it") from None
        if note:
            print(f"[sweep] {note}", flush=True)
    _check_checkpoint(uri, run_id)
    parts = list(spec.pretrain.freeze)  # loaded from the pretrained checkpoint and kept fixed in every trial
    return [f"train.init_from=runs:/{run_id}", f"tracking.uri='{uri}'", f"train.init_parts=[{','.join(parts)}]",
            f"train.freeze=[{','.join(parts)}]"]


def with_progress(ref, uri: str, parent_id: str, steps: int, every: float = 15.0, share: float = 0.05):
    """Wait for the pretrain task, printing its step, loss and ETA (read back from its run in the store, so it works
    wherever the task runs) each time it has gone `share` of its steps further; -> `ref`."""
    import mlflow
    import ray

    client = mlflow.MlflowClient(tracking_uri=uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    first, shown = None, -1.0
    while not ray.wait([ref], timeout=every)[0]:
        found = client.search_runs(experiments, tag_filter({Tag.PARENT: parent_id, Tag.ROLE: Role.PRETRAIN}),
                                   max_results=1)
        history = client.get_metric_history(found[0].info.run_id, "train/loss") if found else []
        if not history:
            continue
        step, loss, now = history[-1].step, history[-1].value, time.time()
        first = first or (now, step)
        if step - shown < share * steps:
            continue
        shown = step
        pace = (now - first[0]) / (step - first[1]) if step > first[1] else None
        eta = f"{(steps - step) * pace / 60:.1f} min" if pace else "?"
        print(f"[sweep] pretrain: step {step}/{steps}, loss {loss:.4f} | ETA {eta}", flush=True)
    return ref


def _check_checkpoint(uri: str, run_id: str) -> None:
    """Every trial loads the pretrained parts from this run's artifact: it must be there before any trial starts."""
    import mlflow

    from zoo.store.runs import CHECKPOINT_ARTIFACT

    if not mlflow.MlflowClient(tracking_uri=uri).list_artifacts(run_id, CHECKPOINT_ARTIFACT):
        raise ConfigError(f"the pretrain run {run_id} has no {CHECKPOINT_ARTIFACT} artifact in {uri}, so no trial could "
                          "load it; delete that run (zoo ui) and run the sweep again to pretrain afresh")


def _alive_nodes() -> list[dict]:
    """Each live node's total resources: a task asking for more CPUs than any one node has would wait forever."""
    import ray

    return [n["Resources"] for n in ray.nodes() if n.get("Alive")]


def cached_pretrain(uri: str, key: str) -> str | None:
    """A FINISHED pretrain run with this config key and its checkpoint artifact, from any earlier sweep."""
    import mlflow

    from zoo.store.runs import CHECKPOINT_ARTIFACT

    client = mlflow.MlflowClient(tracking_uri=uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    for run in client.search_runs(experiments, tag_filter({Tag.PRETRAIN_KEY: key}, "FINISHED"),
                                  order_by=["attributes.start_time DESC"]):
        if client.list_artifacts(run.info.run_id, CHECKPOINT_ARTIFACT):
            return run.info.run_id
    return None


def pretrain_task(job: dict) -> tuple[str, str | None]:
    """The pretrain stage in a Ray worker: train into this node's cache, log to the store; -> its run id and a
    line to print when the node's cache held another store's run (not resumed)."""
    import torch

    from zoo.store.tracker import MlflowTracker
    from zoo.train import train

    torch.set_num_threads(job["threads"])
    os.environ.setdefault("ZOO_HOME", job["home"])  # as in trial_fn: the node's own state root when it set one
    os.environ.setdefault("ZOO_PROJECT", job.get("project", job["home"]))
    cfg = composed(job["overrides"] + [f"device={worker_device(job['device'])}"])
    cfg.train.run_dir = str(cache_dir("pretrain", f"{job['key']}-{store_id(job['uri'])}"))  # one per store
    cfg.train.threads = job["threads"]
    run = finish(cfg)
    tracker = _ChildTracker(MlflowTracker(job["uri"], run.tracking.experiment), job["parent_id"], job["sweep"],
                            job["key"])
    result = train(run, tracker, resume=True, progress=False)
    return result.run_id, result.note


class _ChildTracker:
    """An MlflowTracker whose run is the pretrain child of the sweep's parent run."""

    def __init__(self, tracker, parent_id: str, sweep: str, key: str):
        self.tracker, self.parent_id, self.sweep, self.key = tracker, parent_id, sweep, key

    def start(self, run, run_name, run_id=None):
        tags = {Tag.PARENT: self.parent_id, Tag.SWEEP: self.sweep, Tag.ROLE: Role.PRETRAIN.value,
                Tag.PRETRAIN_KEY: self.key}
        if run_id is not None and not self._ours(run_id):  # the node's cache holds a run of another sweep or store
            run_id = None
        if run_id is None:  # killed before it stored its id: the parent's one pretrain run, found by its tags
            found = self.tracker.client.search_runs(
                [self.tracker.experiment_id],
                tag_filter({Tag.PARENT: self.parent_id, Tag.ROLE: Role.PRETRAIN}), max_results=1)
            run_id = found[0].info.run_id if found else None
        run_id = self.tracker.start(run, "pretrain", run_id, tags=tags)  # tagged from its first moment
        for key, value in {Tag.NODE_IP: node_ip(), **gpu_tags()}.items():
            self.tracker.tag(key, value)
        fault("pretrain_before_checkpoint")
        return run_id

    def _ours(self, run_id: str) -> bool:
        from mlflow.exceptions import MlflowException

        try:
            return self.tracker.client.get_run(run_id).data.tags.get(Tag.PARENT) == self.parent_id
        except MlflowException:
            return False

    def __getattr__(self, name):
        return getattr(self.tracker, name)
