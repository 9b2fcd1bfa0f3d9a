"""`zoo sweep`: Ray Tune runs the trials, the driver logs them to MLflow (parent run + one child per trial)."""
from __future__ import annotations

import contextlib
import json
import os
import shlex
import sys
import time
from pathlib import Path

from registry import ConfigError
from zoo import cache_dir, state_root
from zoo.config import build_lam, load_config
from zoo.faults import fault
from zoo.sweep.names import search_name
from zoo.sweep.spec import (
    SweepSpec,
    Trial,
    base_overrides,
    load_trials,
    spec_hash,
    trial_count,
    trial_overrides,
    trial_steps,
    trials,
)
from zoo.tracking import SESSION_METRIC, init_store, resolve_uri, store_id


class TuneReporter:
    """The trial side of tracking: buffers what `train` logs and hands it to Tune; the driver writes MLflow."""

    def __init__(self):
        self.history: list[tuple[dict, int, int]] = []  # (values, step, ms since the epoch when measured)
        self.latest: dict[str, float] = {}  # carried across reports: schedulers read their metric from every one
        self.figures: dict[str, bytes] = {}
        self.texts: dict[str, str] = {}
        self.tags: dict[str, str] = {"zoo.node_ip": node_ip(), **gpu_tags()}

    def start(self, cfg, run_name, run_id=None):
        return run_id

    def tag(self, key: str, value: str) -> None:
        self.tags[key] = value

    def metrics(self, values: dict, step: int) -> None:
        self.history.append((dict(values), step, int(time.time() * 1000)))
        if any(k.startswith("val/") for k in values):
            self._report(step)  # at every validation: live curves in the UI, and what schedulers compare

    def figure(self, name: str, png: bytes) -> None:
        self.figures[name] = png

    def text(self, name: str, text: str) -> None:
        self.texts[name] = text

    def dataset(self, name: str, digest: str, source: str) -> None:
        self.tags["zoo.dataset"] = json.dumps({"name": name, "digest": digest, "source": source})

    def checkpointed(self, path: Path, step: int) -> None:
        from ray import tune

        self._report(step, checkpoint=tune.Checkpoint.from_directory(str(path)))
        fault("trial_after_checkpoint")

    def finish(self, status: str = "FINISHED", message: str | None = None) -> None:
        if status == "FINISHED":
            self._report(None, done=True)

    def _report(self, step, checkpoint=None, done=False):
        from ray import tune

        for values, *_ in self.history:
            self.latest.update(values)
        result = {**self.latest, "zoo_step": step if step is not None else (self.history[-1][1] if self.history else 0),
                  "zoo_history": json.dumps(self.history), "zoo_done": done, "zoo_tags": dict(self.tags)}
        if done:
            result["zoo_figures"] = {k: v.hex() for k, v in self.figures.items()}
            result["zoo_texts"] = dict(self.texts)
        self.history = []
        tune.report(result, checkpoint=checkpoint)


def node_ip() -> str:
    """The address of the Ray node this worker runs on (tagged on each run: where it trained). Not
    ray.util.get_node_ip_address(): in a worker that is the host's outward address, whatever --node-ip-address says."""
    import ray

    node = ray.get_runtime_context().get_node_id()
    return next((n["NodeManagerAddress"] for n in ray.nodes() if n["NodeID"] == node), ray.util.get_node_ip_address())


def gpu_tags() -> dict[str, str]:
    """The GPUs Ray gave this worker, as run tags: Ray's ids and the CUDA_VISIBLE_DEVICES it set (none on CPU)."""
    import ray

    ids = ray.get_gpu_ids()
    if not ids:
        return {}
    return {"zoo.gpu_ids": ",".join(str(i) for i in ids), "zoo.cuda_visible_devices":
            os.environ.get("CUDA_VISIBLE_DEVICES", "")}


def worker_device(requested: str) -> str:
    """The device a worker trains on. ZOO_FAKE_GPUS=1 on a node (tests: a cluster that declares GPUs it does not
    have) trains on the CPU what Ray scheduled on a GPU share, so the scheduling is exercised without a GPU."""
    import torch

    if requested == "cuda" and os.environ.get("ZOO_FAKE_GPUS") == "1" and not torch.cuda.is_available():
        return "cpu"
    return requested


def trial_fn(config: dict) -> None:
    """One Tune trial: compose its config, resume from Tune's last checkpoint if any, train, report."""
    import torch
    from ray import tune

    from zoo.train import train

    torch.set_num_threads(max(1, int(config["threads"])))
    # The node's own state folder when it set one (`ZOO_HOME` in the worker's environment), else the driver's: Tune
    # runs trials in their own folders, where the default (the working directory's project) would be wrong.
    os.environ.setdefault("ZOO_HOME", config["home"])
    overrides = trial_overrides(config)
    trial_dir = Path(tune.get_context().get_trial_dir())
    cfg = load_config(overrides + [f"train.run_dir='{trial_dir / 'checkpoints'}'",
                                   f"device={worker_device(config['device'])}",
                                   f"train.threads={max(1, int(config['threads']))}"])  # Tune's CPUs for this trial
    ckpt = tune.get_checkpoint()
    with ckpt.as_directory() if ckpt else contextlib.nullcontext(None) as restored:
        # Tune's checkpoint when it has one; else our own in the trial dir (Tune may not have recorded the newest
        # before the driver died).
        train(cfg, TuneReporter(), resume=Path(restored) if restored else True, progress=False)


def _pretrain(spec: SweepSpec, parent_id: str, uri: str, resources: dict, device: str, slots: int) -> list[str]:
    """Train the shared stage once per resolved config, return the overrides every trial adds.

    It runs as a Ray task with the resources of the `slots` trials it holds up (one GPU when the cluster has GPUs),
    on whichever node Ray picks; it logs
    its own child run and checkpoint artifact, and is cached in the store: a FINISHED pretrain run with the same
    config key is reused. Trials fetch its checkpoint by run id, so no node needs another's disk."""
    import ray

    from zoo.train import run_key

    cfg = load_config(base_overrides(spec) + spec.pretrain.overrides)
    key = f"{run_key(cfg)}-{cfg.train.steps}steps"  # run_key leaves steps out (for --resume)
    run_id = cached_pretrain(uri, key)
    if run_id:
        print(f"[sweep] reusing the pretrained stage: run {run_id}", flush=True)
    else:
        print(f"[sweep] pretraining {cfg.preset} once, as a Ray task on {device}", flush=True)
        # a killed task (a preempted node) is retried as trials are; it resumes from its node's last checkpoint
        cpus = min(resources["cpu"] * slots, max(1.0, max(n.get("CPU", 0) for n in _alive_nodes())))
        gpus = min(1.0, resources["gpu"] * slots)
        task = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=spec.max_failures,
                          retry_exceptions=False)(pretrain_task)
        job = {"overrides": base_overrides(spec) + list(spec.pretrain.overrides), "parent_id": parent_id,
               "sweep": spec.name, "uri": uri, "home": str(state_root()), "key": key, "device": device,
               "threads": max(1, int(cpus))}
        try:
            run_id, note = ray.get(_with_progress(task.remote(job), uri, parent_id, int(cfg.train.steps)))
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


def _with_progress(ref, uri: str, parent_id: str, steps: int, every: float = 15.0, share: float = 0.05):
    """Wait for the pretrain task, printing its step, loss and ETA (read back from its run in the store, so it works
    wherever the task runs) each time it has gone `share` of its steps further; -> `ref`."""
    import mlflow
    import ray

    client = mlflow.MlflowClient(tracking_uri=uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    first, shown = None, -1.0
    while not ray.wait([ref], timeout=every)[0]:
        found = client.search_runs(experiments, f"tags.`mlflow.parentRunId` = '{parent_id}' and "
                                                "tags.`zoo.role` = 'pretrain'", max_results=1)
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

    from zoo.tracking import CHECKPOINT_ARTIFACT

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

    from zoo.tracking import CHECKPOINT_ARTIFACT

    client = mlflow.MlflowClient(tracking_uri=uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    for run in client.search_runs(experiments, f"tags.`zoo.pretrain_key` = '{key}' and attributes.status = 'FINISHED'",
                                  order_by=["attributes.start_time DESC"]):
        if client.list_artifacts(run.info.run_id, CHECKPOINT_ARTIFACT):
            return run.info.run_id
    return None


def pretrain_task(job: dict) -> tuple[str, str | None]:
    """The pretrain stage in a Ray worker: train into this node's cache, log to the store; -> its run id and a
    line to print when the node's cache held another store's run (not resumed)."""
    import torch

    from zoo.tracking import MlflowTracker
    from zoo.train import train

    torch.set_num_threads(job["threads"])
    os.environ.setdefault("ZOO_HOME", job["home"])  # as in trial_fn: the node's own state root when it set one
    cfg = load_config(job["overrides"] + [f"device={worker_device(job['device'])}"])
    cfg.train.run_dir = str(cache_dir("pretrain", f"{job['key']}-{store_id(job['uri'])}"))  # one per store
    cfg.train.threads = job["threads"]
    tracker = _ChildTracker(MlflowTracker(job["uri"], cfg.tracking.experiment), job["parent_id"], job["sweep"],
                            job["key"])
    result = train(cfg, tracker, resume=True, progress=False)
    return result.run_id, result.note


class _ChildTracker:
    """An MlflowTracker whose run is the pretrain child of the sweep's parent run."""

    def __init__(self, tracker, parent_id: str, sweep: str, key: str):
        self.tracker, self.parent_id, self.sweep, self.key = tracker, parent_id, sweep, key

    def start(self, cfg, run_name, run_id=None):
        tags = {"mlflow.parentRunId": self.parent_id, "zoo.sweep": self.sweep, "zoo.role": "pretrain",
                "zoo.pretrain_key": self.key}
        if run_id is not None and not self._ours(run_id):  # the node's cache holds a run of another sweep or store
            run_id = None
        if run_id is None:  # killed before it stored its id: the parent's one pretrain run, found by its tags
            found = self.tracker.client.search_runs(
                [self.tracker.experiment_id],
                f"tags.`mlflow.parentRunId` = '{self.parent_id}' and tags.`zoo.role` = 'pretrain'", max_results=1)
            run_id = found[0].info.run_id if found else None
        run_id = self.tracker.start(cfg, "pretrain", run_id, tags=tags)  # tagged from its first moment
        for key, value in {"zoo.node_ip": node_ip(), **gpu_tags()}.items():
            self.tracker.tag(key, value)
        fault("pretrain_before_checkpoint")
        return run_id

    def _ours(self, run_id: str) -> bool:
        from mlflow.exceptions import MlflowException

        try:
            return self.tracker.client.get_run(run_id).data.tags.get("mlflow.parentRunId") == self.parent_id
        except MlflowException:
            return False

    def __getattr__(self, name):
        return getattr(self.tracker, name)


def _resources(spec: SweepSpec, max_concurrent: int) -> tuple[dict, str]:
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
    space = {"threads": threads, "device": device, "home": str(state_root())}
    if spec.search is None:
        points = [{"name": t.name, "overrides": base + t.overrides} for t in trials(spec)]
        space["trial"] = tune.grid_search(points)
        return space
    space["overrides"] = base
    space["search"] = {k: _distribution(p) for k, p in spec.search.space.items()}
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
    return search_name(config.get("search", {}))


def tune_objects(spec: SweepSpec, concurrency: int, extra: list[str], threads: float, device: str):
    """The param space and TuneConfig that `run` hands to Tune; built in --dry-run too, without starting Ray."""
    return _param_space(spec, extra, threads, device), _tune_config(spec, concurrency)


def dry_run(spec: SweepSpec, configs: list, concurrency: int) -> int:
    import torch

    space, tune_config = tune_objects(spec, concurrency, [], 1.0, "cpu")
    if tune_config.search_alg is not None:  # converts the space to Optuna's distributions, as the Tuner will
        tune_config.search_alg.set_search_properties(spec.search.metric, spec.search.mode, space)
    rows = []
    named = trials(spec) if spec.search is None else [Trial("(sampled by Optuna)", [], {})]
    for t, cfg in zip(named, configs, strict=True):  # composed once, by load_trials
        with torch.device("meta"):
            params = sum(build_lam(cfg).part_params().values())
        rows.append((t.name, cfg.idm.name, cfg.fdm.name, cfg.processor.name, params))
    print(f"sweep {spec.name}: {len(rows)} trial(s){'' if spec.search is None else f' x {spec.search.num_samples}'}"
          f"{', after a pretrain stage' if spec.pretrain else ''}")
    print(f"  {'trial':<32} {'idm':<10} {'fdm':<8} {'processor':<10} {'params':>9}")
    for name, idm, fdm, proc, params in rows:
        print(f"  {name:<32} {idm:<10} {fdm:<8} {proc:<10} {params / 1e6:>8.2f}M")
    searcher, scheduler = tune_config.search_alg, tune_config.scheduler
    print(f"  tune: {type(searcher).__name__ if searcher else 'grid search'}"
          + (f" ({spec.search.sampler}, seed {spec.search.seed}) on {spec.search.metric} ({spec.search.mode})"
             if searcher else "")
          + (f", ASHA on {scheduler.metric} (grace {spec.search.scheduler.grace_period}, max_t {scheduler._max_t})"
             if scheduler else "") + f", {concurrency} at once")
    return 0


def _storage(path: str) -> str:
    """Tune's storage: a local folder (made absolute) or a pyarrow URI (s3://, gs://, ...), checked writable now."""
    if "://" in path:
        import pyarrow.fs

        try:
            pyarrow.fs.FileSystem.from_uri(path)
        except (pyarrow.ArrowException, ValueError, OSError) as err:
            raise ConfigError(f"--storage-path {path}: not a usable storage URI ({err})") from None
        return path
    folder = Path(path).expanduser().resolve()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / ".zoo-write-test").write_text("")
        (folder / ".zoo-write-test").unlink()
    except OSError as err:
        raise ConfigError(f"--storage-path {path}: not writable ({err.strerror}); give a folder you can write to, "
                          "shared by every node on a cluster") from None
    return str(folder)


def run(file: str, overrides: list[str] = (), resume: bool = False, address: str | None = None,
        tracking_uri: str | None = None, max_concurrent: int | None = None, is_dry_run: bool = False,
        storage_path: str | None = None) -> int:
    spec, configs = load_trials(file, list(overrides))
    if max_concurrent is not None and max_concurrent < 1:
        raise ConfigError(f"--max-concurrent {max_concurrent}: must be >= 1 (default: the sweep's max_concurrent, "
                          f"{spec.max_concurrent})")
    concurrency = max_concurrent or spec.max_concurrent
    if is_dry_run:
        return dry_run(spec, configs, concurrency)
    import mlflow
    import ray
    from ray import tune

    from zoo.sweep.callback import MlflowSweepCallback, find_or_create_parent

    ray_dir = cache_dir("ray")
    previous = _previous_session(ray_dir, spec.name, tracking_uri) if resume else None
    uri = previous["uri"] if resume else resolve_uri(tracking_uri)
    storage = _storage(storage_path or (previous.get("storage") if resume else None) or str(ray_dir))
    experiment_id = init_store(uri)  # once, before any trial, so no two processes migrate a fresh store
    client = mlflow.MlflowClient(tracking_uri=uri)
    if resume:
        _check_parent(client, previous["parent_run_id"], spec.name, uri)

    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # our own progress line replaces Tune's tables
    os.environ.setdefault("TUNE_DISABLE_STRICT_METRIC_CHECKING", "1")  # search metrics arrive with the final result
    joining = address or os.environ.get("RAY_ADDRESS")  # a cluster sets its own resources
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 **({} if joining else {"num_cpus": os.cpu_count()}))
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise ConfigError(f"cannot join the Ray cluster at {joining}: {str(err).strip().splitlines()[0]}; check "
                          "--address / RAY_ADDRESS (`ray status` on the head node)") from None
    try:
        resources, device = _resources(spec, concurrency)
        if resume:
            exp_dir, parent_id = previous["exp_dir"], previous["parent_run_id"]
        else:
            exp_dir = f"{storage.rstrip('/')}/{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
            command = shlex.join(["zoo", "sweep", file, *overrides])
            parent_id = find_or_create_parent(client, experiment_id, spec, spec_hash(spec), command)
            _save_session(ray_dir, spec.name, {"exp_dir": exp_dir, "parent_run_id": parent_id, "uri": uri,
                                               "storage": storage})
        client.update_run(parent_id, status="RUNNING")
        session_started = time.time()
        if resume and client.get_run(parent_id).data.tags.get("zoo.error"):
            client.delete_tag(parent_id, "zoo.error")  # the interruption it recorded is over
        extra = _pretrain(spec, parent_id, uri, resources, device, concurrency) if spec.pretrain else []
        trainable = tune.with_resources(trial_fn, resources)
        name = exp_dir.rstrip("/").rsplit("/", 1)[-1]
        if resume and tune.Tuner.can_restore(exp_dir):
            # The run config, our callback included, is restored from Tune's own pickle of it.
            tuner = tune.Tuner.restore(exp_dir, trainable, resume_unfinished=True, resume_errored=True)
        else:
            space, tune_config = tune_objects(spec, concurrency, extra, resources["cpu"], device)
            tuner = tune.Tuner(trainable, param_space=space, tune_config=tune_config,
                               run_config=tune.RunConfig(
                                   name=name, storage_path=storage, verbose=0,
                                   callbacks=[MlflowSweepCallback(uri, experiment_id, parent_id, spec, trial_name)],
                                   # the final checkpoint is the run's artifact; one before it covers a retry
                                   checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                                   # a retried trial (a preempted node) resumes from its checkpoint, same MLflow run
                                   failure_config=tune.FailureConfig(max_failures=spec.max_failures)))
        results = None
        try:
            with _one_line_trial_errors():
                results = tuner.fit()  # Ctrl-C: Tune saves its state and returns with trials unfinished
        except KeyboardInterrupt:  # a second Ctrl-C
            pass
        finally:
            _log_session(client, parent_id, session_started)
        ended = None if results is None else results.num_terminated + results.num_errors
        if results is None or ended < trial_count(spec):
            _record_interruption(client, parent_id, spec, ended)
            raise KeyboardInterrupt
        failed = [(r.config and trial_name(r.config), r.error, Path(r.path) / "error.txt") for r in results if r.error]
        client.set_terminated(parent_id, status="FAILED" if failed else "FINISHED")
    finally:
        ray.shutdown()
    print(f"[sweep] {spec.name}: parent run {parent_id} in {uri}")
    from zoo.table import print_table
    from zoo.ui import save_view

    try:
        print_table(client, parent_id, spec)
        save_view(client, client.get_run(parent_id))
        print(f"[sweep] more: zoo table {spec.name} --format latex | zoo report {spec.name} | zoo ui")
    except Exception as err:  # noqa: BLE001 (the table is a convenience; the runs are what matters)
        print(f"[sweep] no table ({type(err).__name__}: {err}); the runs are in MLflow", file=sys.stderr)
    if failed:
        print(f"[sweep] {len(failed)} trial(s) failed:", file=sys.stderr)
        for name, err, where in failed:
            line = str(err).strip().splitlines()[-1] if err else "unknown error"
            print(f"  {name}: {line}" + (f" (traceback: {where})" if where.exists() else ""), file=sys.stderr)
        return 1
    return 0


def _sessions(ray_dir: Path, name: str) -> dict[Path, dict]:
    """This sweep's last session on each store it ran on: `<name>-<store id>.json` (`<name>.json`: older zoo)."""
    found = {}
    for path in sorted(ray_dir.glob(f"{name}*.json")):
        if path.stem == name or (path.stem.startswith(f"{name}-") and len(path.stem) == len(name) + 9):
            with contextlib.suppress(OSError, ValueError):
                found[path] = json.loads(path.read_text())
    return found


def _save_session(ray_dir: Path, name: str, session: dict) -> None:
    """Kept per store, so a sweep run on another store since is still resumed on this one."""
    ray_dir.mkdir(parents=True, exist_ok=True)
    for path, old in _sessions(ray_dir, name).items():
        if old.get("uri") == session["uri"]:
            path.unlink()
    (ray_dir / f"{name}-{store_id(session['uri'])}.json").write_text(json.dumps(session))


def _previous_session(ray_dir: Path, name: str, tracking_uri: str | None) -> dict:
    """--resume: the sweep's last session on the store named (--tracking-uri or $MLFLOW_TRACKING_URI), else on the
    one store it ran on."""
    sessions = list(_sessions(ray_dir, name).values())
    stores = sorted({s.get("uri") for s in sessions})
    if tracking_uri or os.environ.get("MLFLOW_TRACKING_URI") or len(stores) > 1:
        wanted = resolve_uri(tracking_uri)
        sessions = [s for s in sessions if s.get("uri") == wanted]
        if not sessions:
            ran = f" (it ran on {', '.join(stores)}: pass that as --tracking-uri)" if stores else ""
            raise ConfigError(f"--resume: sweep '{name}' has no earlier run on {wanted}{ran}; to start it there, run "
                              "it without --resume")
    if not sessions:
        raise ConfigError(f"--resume: sweep '{name}' has no earlier run here ({ray_dir}); run it without --resume")
    return sessions[0]


def _check_parent(client, parent_id: str, name: str, uri: str) -> None:
    from mlflow.exceptions import MlflowException

    try:
        client.get_run(parent_id)
    except MlflowException:
        raise ConfigError(f"--resume: the parent run {parent_id} of sweep '{name}' is not in {uri} (the store was "
                          "deleted or replaced since); run the sweep without --resume") from None


def _log_session(client, parent_id: str, started: float) -> None:
    """Minutes this `zoo sweep` ran, one point per session: a resumed sweep's time without its pauses."""
    step = len(client.get_metric_history(parent_id, SESSION_METRIC))
    client.log_metric(parent_id, SESSION_METRIC, (time.time() - started) / 60, step=step)


def _record_interruption(client, parent_id: str, spec: SweepSpec, ended: int | None) -> None:
    """An interrupted sweep is KILLED, parent and unfinished trials, with the command that continues it."""
    from mlflow.entities import ViewType

    children = client.search_runs([client.get_run(parent_id).info.experiment_id],
                                  f"tags.`mlflow.parentRunId` = '{parent_id}' and attributes.status = 'RUNNING'",
                                  run_view_type=ViewType.ACTIVE_ONLY, max_results=10000)
    for child in children:
        client.set_tag(child.info.run_id, "zoo.error", "interrupted with its sweep")
        client.set_terminated(child.info.run_id, status="KILLED")
    done = "" if ended is None else f" after {ended} of {trial_count(spec)} trials"
    client.set_tag(parent_id, "zoo.error", f"interrupted{done}; `zoo sweep {spec.name} --resume` continues it")
    client.set_terminated(parent_id, status="KILLED")


@contextlib.contextmanager
def _one_line_trial_errors():
    """Tune logs each failed trial's whole traceback; the callback prints one line and the error file instead."""
    import logging

    drop = logging.Filter()
    drop.filter = lambda record: not str(record.msg).startswith("Trial task failed")
    logger = logging.getLogger("ray.tune.execution.tune_controller")
    logger.addFilter(drop)
    try:
        yield
    finally:
        logger.removeFilter(drop)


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
            if self.metric in result:
                super().on_trial_result(trial_id, result)

    s = spec.search
    scheduler = None
    if s.scheduler is not None:
        from ray.tune.schedulers import ASHAScheduler

        scheduler = ASHAScheduler(metric=s.scheduler.metric, mode=s.scheduler.mode, time_attr="zoo_step",
                                  max_t=trial_steps(spec), grace_period=s.scheduler.grace_period,
                                  reduction_factor=s.scheduler.reduction_factor)
    searcher = FinalMetricOptuna(metric=s.metric, mode=s.mode, sampler=_sampler(s.sampler, s.seed))
    return tune.TuneConfig(search_alg=searcher, scheduler=scheduler,
                           num_samples=s.num_samples, max_concurrent_trials=concurrency, reuse_actors=True,
                           trial_name_creator=lambda t: trial_name(t.config),
                           trial_dirname_creator=lambda t: f"trial_{t.trial_id}")

