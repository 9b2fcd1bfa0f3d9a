"""`zoo sweep --dry-run`'s time estimate: calibrated once per machine and model kind, then read from the cache."""
import json
import time

import pytest
import yaml

from zoo.cli import main as zoo
from zoo.sweep import estimate
from zoo.sweep.estimate import PER_TRIAL_S, _seconds, machine_key, pack, speed_scale
from zoo.sweep.spec import load_trials


def test_trials_are_packed_into_the_slots_and_slowed_past_the_cores():
    assert pack([10.0] * 4, slots=2, cores=2) == pytest.approx(2 * (10 + PER_TRIAL_S))
    assert pack([10.0] * 4, slots=4, cores=2) == pytest.approx(2 * (10 + PER_TRIAL_S))  # 4 at once, half speed each
    assert pack([30.0, 10.0, 10.0], slots=2, cores=2) == pytest.approx(30 + PER_TRIAL_S)
    assert pack([], slots=2, cores=2) == 0


def test_calibration_times_cpu_seconds_so_time_off_the_core_is_left_out():
    # a step while another process holds the core is the same step: only this thread's CPU time counts
    assert _seconds(lambda: time.sleep(0.3)) < 0.05
    busy = _seconds(lambda: sum(i * i for i in range(300_000)))
    assert busy > 0.005


def test_a_machine_that_slowed_since_its_calibration_rescales_the_cached_costs():
    assert speed_scale(80.0, 85.0) == 1.0 and speed_scale(80.0, 70.0) == 1.0  # the reference's jitter
    assert speed_scale(80.0, 32.0) == pytest.approx(2.5)  # 2.5x slower now: every cost 2.5x
    assert speed_scale(40.0, 80.0) == pytest.approx(0.5)


def test_a_dry_run_prints_an_estimate_and_caches_its_calibration(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ZOO_ESTIMATE", "1")
    monkeypatch.setattr(estimate, "matmul_rate", lambda: 60.0)  # one machine speed throughout, until said
    monkeypatch.setenv("ZOO_HOME", str(tmp_path))
    path = tmp_path / "t_est.yaml"
    path.write_text(yaml.safe_dump({"name": "t_est", "grid": {"fdm": ["add", "at"], "seed": [0, 1]}, "base": {
        "preset": "act_lam", "scale": "tiny", "data": "shapes",
        "overrides": ["eval.metrics=[util]", "eval.windows=32", "train.steps=20"]}}))
    assert zoo(["sweep", str(path), "--dry-run"]) == 0
    first = capsys.readouterr().out
    assert "min on this machine" in first and "calibrated 2 model kind(s) now" in first, first
    assert "timing 2 model kind(s)" in first and "model kind 2/2" in first  # said before it measures
    cache = json.loads((tmp_path / ".cache" / "estimate" / f"{machine_key()}.json").read_text())
    assert len(cache) == 2 and all(c["step_s"] > 0 and c["eval_window_s"] >= 0 for c in cache.values())
    assert zoo(["sweep", str(path), "--dry-run"]) == 0
    second = capsys.readouterr().out
    assert "calibrated" not in second and "timing" not in second  # the second dry run measures nothing
    line = lambda out: next(x for x in out.splitlines() if "estimate:" in x)
    assert line(first).split(" [")[0] == line(second)
    assert "rescaled" not in first
    monkeypatch.setattr(estimate, "matmul_rate", lambda: 30.0)  # the VM runs at half its speed now
    assert zoo(["sweep", str(path), "--dry-run"]) == 0
    slow = capsys.readouterr().out
    assert "model kind(s) now" not in slow and "runs at 0.50x its rate when calibrated" in slow, slow
    spec, configs = load_trials(str(path))
    training = lambda e: e["trials_min"] * 60 - 4 * PER_TRIAL_S  # one slot: 4 trials one after another
    now = estimate.estimate(spec, configs, 1, measure=False)
    monkeypatch.setattr(estimate, "matmul_rate", lambda: 60.0)
    then = estimate.estimate(spec, configs, 1, measure=False)
    assert now["speed"] == 0.5 and then["speed"] == 1.0
    assert training(now) == pytest.approx(2 * training(then))  # every trial's training and evaluation 2x
