"""`zoo sweep`: the driver. Ray Tune runs the trials (zoo/sweep/worker.py), after the pretrain stage if the file has
one (zoo/sweep/pretrain.py); this process alone logs them to MLflow (parent run + one child per trial,
zoo/sweep/callback.py), so SQLite never races."""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shlex
import sys
import time
from pathlib import Path

from registry import ConfigError
from zoo import cache_dir
from zoo.atomic import atomic_write
from zoo.config import build_lam
from zoo.diskfull import NOTHING_TO_RESUME, full_disk
from zoo.stopping import sigterm_as_ctrl_c
from zoo.store.backend import init_store
from zoo.store.runs import SESSION_METRIC, create_parent, reopen_run
from zoo.store.tags import Tag, tag_filter
from zoo.store.uri import resolve_uri, store_id
from zoo.sweep import cluster
from zoo.sweep.pretrain import pretrain_stage
from zoo.sweep.spec import SweepSpec, Trial, load_trials, search_seeds, seedless, spec_hash, trial_count, trials
from zoo.sweep.tune_state import KeepStateWhole, mend
from zoo.sweep.tuner import trial_name, trial_resources, tune_objects
from zoo.sweep.worker import trial_fn


def dry_run(spec: SweepSpec, configs: list, concurrency: int, tracking_uri: str | None = None) -> int:
    import torch

    space, tune_config = tune_objects(spec, concurrency, [], 1.0, "cpu")
    if tune_config.search_alg is not None:  # converts the space to Optuna's distributions, as the Tuner will
        searcher = tune_config.search_alg
        searcher.set_search_properties(searcher.metric, searcher.mode, space)
    rows = []
    named = trials(spec) if spec.search is None else [Trial("(sampled by Optuna)", [], {})]
    counted = {}
    for t, run in zip(named, configs, strict=True):  # composed once, by load_trials
        if seedless(t) not in counted:  # a seed changes no shape
            with torch.device("meta"):
                counted[seedless(t)] = sum(build_lam(run).part_params().values())
        params = counted[seedless(t)]
        rows.append((t.name, *(run.parts[slot].entry.name for slot in ("idm", "fdm", "processor")), params))
    seeds = search_seeds(spec)
    times = f" x {spec.search.num_samples}" + (f" points x {len(seeds)} seeds" if seeds else "") if spec.search else ""
    print(f"sweep {spec.name}: {len(rows)} trial(s){times}"
          f"{', after a pretrain stage' if spec.pretrain else ''}")
    print(f"  {'trial':<32} {'idm':<10} {'fdm':<8} {'processor':<10} {'params':>9}")
    for name, idm, fdm, proc, params in rows:
        print(f"  {name:<32} {idm:<10} {fdm:<8} {proc:<10} {params / 1e6:>8.2f}M")
    searcher, scheduler = tune_config.search_alg, tune_config.scheduler
    print(f"  tune: {type(getattr(searcher, 'searcher', searcher)).__name__ if searcher else 'grid search'}"
          + (f" ({spec.search.sampler}, seed {spec.search.seed}) on "
             + ", ".join(f"{m} ({mode})" for m, mode in spec.search.objectives)
             if searcher else "")
          + (f", ASHA on {scheduler.metric} (grace {spec.search.scheduler.grace_period}, max_t {scheduler._max_t})"
             if scheduler else "") + f", {concurrency} at once")
    from zoo.sweep.estimate import describe, enabled, estimate, pretrain_cached

    if enabled():  # the validation above is shown first: a first dry run then times the model kinds
        sys.stdout.flush()
        print(describe(estimate(spec, configs, concurrency, pretrain_cached(spec, tracking_uri),
                                announce=lambda line: print(line, flush=True))))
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
    """`zoo sweep`: its store and parent run, Ray, the pretrain stage and the trials, then the table."""
    spec, configs = load_trials(file, list(overrides))
    if max_concurrent is not None and max_concurrent < 1:
        raise ConfigError(f"--max-concurrent {max_concurrent}: must be >= 1 (default: the sweep's max_concurrent, "
                          f"{spec.max_concurrent})")
    concurrency = max_concurrent or spec.max_concurrent
    if is_dry_run:
        return dry_run(spec, configs, concurrency, tracking_uri)
    import ray

    s = _open_store(spec, resume, tracking_uri, storage_path)
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # our own progress line replaces Tune's tables
    os.environ.setdefault("TUNE_DISABLE_STRICT_METRIC_CHECKING", "1")  # search metrics arrive with the final result
    cluster.init(address)  # a local cluster listens on 127.0.0.1 only (zoo/sweep/cluster.py)
    sigterm_as_ctrl_c()  # replaces ray.init's handler, which would exit with trials left RUNNING
    try:
        resources, device = trial_resources(spec, concurrency)
        _open_parent(s, shlex.join(["zoo", "sweep", file, *overrides]))
        _log_estimate(s.client, s.parent_id, spec, configs, concurrency, s.uri)
        results = _trials(s, resources, device, concurrency)
        failed = _close_parent(s, results)
    finally:
        ray.shutdown()
    _print_table(s)
    if failed:
        print(f"[sweep] {len(failed)} trial(s) failed:", file=sys.stderr)
        for name, err, where in failed:
            line = str(err).strip().splitlines()[-1] if err else "unknown error"
            print(f"  {name}: {line}" + (f" (traceback: {where})" if where.exists() else ""), file=sys.stderr)
        return 1
    return 0


@dataclasses.dataclass
class _Sweep:
    """One `zoo sweep` session: the sweep, its store and (once opened) its parent run and Tune folder."""

    spec: SweepSpec
    resume: bool
    ray_dir: Path
    previous: dict | None  # --resume: the last session's record
    uri: str
    storage: str
    experiment_id: str
    client: object  # mlflow.MlflowClient
    exp_dir: str = ""
    parent_id: str = ""


def _open_store(spec: SweepSpec, resume: bool, tracking_uri: str | None, storage_path: str | None) -> _Sweep:
    """The store (created once, before any trial, so no two processes migrate a fresh one) and Tune's storage; on
    --resume those of the last session, whose parent run must still be there."""
    import mlflow

    ray_dir = cache_dir("ray")
    previous = _previous_session(ray_dir, spec.name, tracking_uri) if resume else None
    uri = previous["uri"] if resume else resolve_uri(tracking_uri)
    storage = _storage(storage_path or (previous.get("storage") if resume else None) or str(ray_dir))
    experiment_id = init_store(uri)
    client = mlflow.MlflowClient(tracking_uri=uri)
    if resume:
        _check_parent(client, previous["parent_run_id"], spec.name, uri)
    return _Sweep(spec, resume, ray_dir, previous, uri, storage, experiment_id, client)


def _open_parent(s: _Sweep, command: str) -> None:
    """A new parent run and Tune folder, or the resumed ones, marked RUNNING."""
    if s.resume:
        s.exp_dir, s.parent_id = s.previous["exp_dir"], s.previous["parent_run_id"]
    else:
        s.exp_dir = f"{s.storage.rstrip('/')}/{s.spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        s.parent_id = _new_parent(s.client, s.experiment_id, s.spec, command, s.ray_dir,
                                  {"exp_dir": s.exp_dir, "uri": s.uri, "storage": s.storage})
    reopen_run(s.client, s.parent_id)  # RUNNING; a resumed one's recorded interruption is over


def _trials(s: _Sweep, resources: dict, device: str, concurrency: int):
    """The pretrain stage, then Tune's trials: -> Tune's results, or None when Ctrl-C or SIGTERM stopped the
    pretrain stage (one path then records the sweep KILLED). The session's minutes are logged either way."""
    from ray import tune

    started, results = time.time(), None
    try:
        extra = pretrain_stage(s.spec, s.parent_id, s.uri, resources, device, concurrency) if s.spec.pretrain else []
        tuner = _tuner(s, tune.with_resources(trial_fn, resources), extra, resources, device, concurrency)
        with _one_line_trial_errors():
            results = tuner.fit()  # Ctrl-C: Tune saves its state and returns with trials unfinished
    except KeyboardInterrupt:  # in the pretrain stage, or a second Ctrl-C
        pass
    except Exception as err:
        _stopped_by_full_disk(err, s.client, s.parent_id, s.spec)
        raise
    finally:
        _log_session(s.client, s.parent_id, started)
    return results


def _tuner(s: _Sweep, trainable, extra: list[str], resources: dict, device: str, concurrency: int):
    """Tune's Tuner: restored from its own state on --resume (its run config, our callback included, comes from
    Tune's pickle of it), else new."""
    from ray import tune

    from zoo.sweep.callback import MlflowSweepCallback

    if s.resume and tune.Tuner.can_restore(s.exp_dir):
        _trim_torn_logs(s.exp_dir)
        if "://" not in s.exp_dir:
            mend(Path(s.exp_dir))
        return tune.Tuner.restore(s.exp_dir, trainable, resume_unfinished=True, resume_errored=True)
    space, tune_config = tune_objects(s.spec, concurrency, extra, resources["cpu"], device)
    return tune.Tuner(trainable, param_space=space, tune_config=tune_config, run_config=tune.RunConfig(
        name=s.exp_dir.rstrip("/").rsplit("/", 1)[-1], storage_path=s.storage, verbose=0,
        log_to_file=True,  # each trial's stdout/stderr: a failed one's go to its run
        callbacks=[MlflowSweepCallback(s.uri, s.experiment_id, s.parent_id, s.spec, trial_name), KeepStateWhole()],
        # the final checkpoint is the run's artifact; one before it covers a retry
        checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
        # a retried trial (a preempted node) resumes from its checkpoint, same run
        failure_config=tune.FailureConfig(max_failures=s.spec.max_failures)))


def _close_parent(s: _Sweep, results) -> list:
    """The parent FINISHED or FAILED: -> the failed trials as (name, error, error file). A sweep with trials left
    unfinished was interrupted: recorded KILLED, with the command that continues it (KeyboardInterrupt)."""
    ended = None if results is None else results.num_terminated + results.num_errors
    if results is None or ended < trial_count(s.spec):
        _record_interruption(s.client, s.parent_id, s.spec, ended)
        raise KeyboardInterrupt
    failed = [(r.config and trial_name(r.config), r.error, Path(r.path) / "error.txt") for r in results if r.error]
    for _, err, _ in failed:  # a trial that failed on a full disk fails the sweep with the disk's one line
        _stopped_by_full_disk(err, s.client, s.parent_id, s.spec, reraise=True)
    s.client.set_terminated(s.parent_id, status="FAILED" if failed else "FINISHED")
    return failed


def _print_table(s: _Sweep) -> None:
    """The sweep's table, printed and logged to its parent run, and its saved view in the MLflow UI."""
    from zoo.render.table import FORMATS, parent_table
    from zoo.ui import save_view

    print(f"[sweep] {s.spec.name}: parent run {s.parent_id} in {s.uri}")
    try:
        heading, text = parent_table(s.client, s.parent_id, s.spec)
        print(f"\n{heading}\n{text}\n")
        s.client.log_text(s.parent_id, text, f"tables/{s.spec.name}{FORMATS['md']}")
        save_view(s.client, s.client.get_run(s.parent_id))
        print(f"[sweep] more: zoo table {s.spec.name} --format latex | zoo report {s.spec.name} | zoo ui")
    except Exception as err:  # noqa: BLE001 (the table is a convenience; the runs are what matters)
        print(f"[sweep] no table ({type(err).__name__}: {err}); the runs are in MLflow", file=sys.stderr)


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
    atomic_write(ray_dir / f"{name}-{store_id(session['uri'])}.json", json.dumps(session))


def _new_parent(client, experiment_id: str, spec: SweepSpec, command: str, ray_dir: Path, session: dict) -> str:
    """The parent run and the session file --resume finds it by: both, or (a full disk) neither, and a note that
    there is nothing to resume yet."""
    parent_id = None
    try:
        # `command`: the `zoo sweep ...` line that reproduces this sweep (zoo results prints it)
        parent_id = create_parent(client, experiment_id, spec.name,
                                  json.dumps(dataclasses.asdict(spec), indent=1, default=str),
                                  {Tag.SPEC_HASH: spec_hash(spec), Tag.COMMAND: command}, spec.description or spec.name)
        _save_session(ray_dir, spec.name, {**session, "parent_run_id": parent_id})
    except Exception as err:
        if parent_id is not None:
            with contextlib.suppress(Exception):  # the store may be the full one
                client.delete_run(parent_id)
        err.add_note(NOTHING_TO_RESUME)
        raise
    return parent_id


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


def _log_estimate(client, parent_id: str, spec: SweepSpec, configs: list, concurrency: int, uri: str) -> None:
    """The dry run's estimate (sweep/estimate_min), beside the sweep/session_min this session will log."""
    from zoo.sweep.estimate import ESTIMATE_METRIC, RATE_METRIC, NotCalibrated, enabled, estimate, pretrain_cached

    if not enabled():
        return
    try:
        e = estimate(spec, configs, concurrency, pretrain_cached(spec, uri), measure=False)
    except NotCalibrated:  # calibrating here would cost the sweep minutes: the dry run does it once per machine
        print(f"[sweep] no time estimate logged: `zoo sweep {spec.name} --dry-run` calibrates one for this machine",
              flush=True)
        return
    except Exception as err:  # noqa: BLE001 (an estimate must never stop a sweep)
        print(f"[sweep] no time estimate ({type(err).__name__}: {err})", file=sys.stderr)
        return
    step = len(client.get_metric_history(parent_id, ESTIMATE_METRIC))
    client.log_metric(parent_id, ESTIMATE_METRIC, e["minutes"], step=step)
    client.log_metric(parent_id, RATE_METRIC, e["matmul_gflops"], step=step)  # how fast the machine was then
    rescaled = f" (rescaled to its speed now, {e['speed']:.2f}x the calibration's)" if e["speed"] != 1.0 else ""
    print(f"[sweep] estimate: about {max(1, round(e['minutes']))} min on this machine{rescaled}", flush=True)


def _log_session(client, parent_id: str, started: float) -> None:
    """Minutes this `zoo sweep` ran, one point per session: a resumed sweep's time without its pauses."""
    step = len(client.get_metric_history(parent_id, SESSION_METRIC))
    client.log_metric(parent_id, SESSION_METRIC, (time.time() - started) / 60, step=step)


def _record_interruption(client, parent_id: str, spec: SweepSpec, ended: int | None) -> None:
    """An interrupted sweep is KILLED, parent and unfinished trials, with the command that continues it."""
    from mlflow.entities import ViewType

    children = client.search_runs([client.get_run(parent_id).info.experiment_id],
                                  tag_filter({Tag.PARENT: parent_id}, "RUNNING"),
                                  run_view_type=ViewType.ACTIVE_ONLY, max_results=10000)
    for child in children:
        client.set_tag(child.info.run_id, Tag.ERROR, "interrupted with its sweep")
        client.set_terminated(child.info.run_id, status="KILLED")
    done = "" if ended is None else f" after {ended} of {trial_count(spec)} trials"
    client.set_tag(parent_id, Tag.ERROR, f"interrupted{done}; `zoo sweep {spec.name} --resume` continues it")
    client.set_terminated(parent_id, status="KILLED")


def _trim_torn_logs(exp_dir: str) -> None:
    """Tune appends each trial's results to result.json and progress.csv (its own writes, not atomic): a full disk or a
    kill can cut the last line, and the next session's lines would be appended onto it, so Tune could not read that
    trial's log again. --resume keeps only the whole lines (MLflow, not these files, is what zoo reads)."""
    if "://" in exp_dir:
        return
    for path in Path(exp_dir).glob("trial_*/*"):
        if path.name not in ("result.json", "progress.csv") or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        lines = text.splitlines(keepends=True)
        whole = [line for line in lines if line.endswith("\n") and (path.suffix != ".json" or _json_line(line))]
        if len(whole) != len(lines):
            atomic_write(path, "".join(whole))


def _json_line(line: str) -> bool:
    try:
        json.loads(line)
    except ValueError:
        return False
    return True


def _stopped_by_full_disk(err: BaseException, client, parent_id: str, spec: SweepSpec, reraise: bool = False) -> None:
    """A full disk interrupts the sweep as Ctrl-C does (KILLED, the --resume command in the parent's zoo.error), if
    the store still has room to say so; zoo/cli.py prints the line."""
    if not full_disk(err)[0]:
        return
    with contextlib.suppress(Exception):  # the store may be the full one
        _record_interruption(client, parent_id, spec, None)
    if reraise:
        raise err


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
