"""`zoo bench eval`: the `util` and `rollout` families' time per 1000 test windows, before and after issue 26.

    before  the code as it was: `reference_rollout` re-runs the FDM over the whole history at every step (quadratic
            in the horizon), and the two families roll out three times from each window's s_0 (util: the inferred z
            and the mean z; rollout: the inferred z again)
    after   the families as they are: `LAM.rollout` steps the FDM with its cache (linear in the horizon),
            `EvalInputs.rollout_errors` runs the inferred-z and mean-z rollouts once, in one batch, for both, and
            teacher forcing reuses the latents instead of a second whole forward

One model per FDM config (`zoo/conf/fdm`, each in act_lam at `--scale`), on random features of the scale's window
shape (the time does not depend on the values); as many training windows as test windows give the mean latent, as
in `zoo train`'s evaluation. After one untimed pass on a single chunk per model and path, both paths run on every
model, round after round, alternating which goes first; the median per path is reported, with the time spent inside
the rollout calls (the rest, latents, decoding and teacher forcing, is nearly the same work in both) and the largest
difference between the two paths' metric values.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import torch

from registry import ConfigError
from zoo.bench.report import commit, machine, markdown_table
from zoo.metrics.common import feature_errors, state_mse
from zoo.metrics.family import EvalInputs, infer_latents
from zoo.metrics.rollout import rollout_from_errors, teacher_forcing_from_errors
from zoo.metrics.utilization import utilization_from_errors

TARGET = 5.0  # issue 26: evaluation at least 5x faster


def reference_rollout(lam, s_first: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """The rollout as it was, for verification and this benchmark only: every step re-runs the FDM on the whole
    history, s_hat_{t+1} = s_hat_t + F(s_hat_{<=t}, z_{<=t})[:, -1]; returns (B,T',P,ds) like `LAM.rollout`."""
    history = [s_first]
    for t in range(z.shape[1]):
        ds_hat = lam.fdm(torch.stack(history, 1), z[:, : t + 1])[:, -1]
        history.append(history[-1] + ds_hat)
    return torch.stack(history[1:], 1)


class _Timed:
    """A function that adds up the seconds spent in its calls."""

    def __init__(self, fn):
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *args):
        t0 = time.perf_counter()
        out = self.fn(*args)
        self.seconds += time.perf_counter() - t0
        return out


@torch.no_grad()
def families_before(inputs: EvalInputs, horizons, rollout=reference_rollout) -> dict[str, float]:
    """The `util` and `rollout` families' values computed as before issue 26: three reference rollouts per window
    (`rollout(lam, s_first, z)`; the benchmark passes a timed `reference_rollout`)."""
    lam = inputs.lam
    z_mean = infer_latents(lam, inputs.feats_train, inputs.chunk).flatten(0, -2).mean(0).to(inputs.device)
    act, const = [], []
    for _, _, s, z in inputs.windows():  # util
        act.append(state_mse(rollout(lam, s[:, 0], z), s).cpu())
        const.append(state_mse(rollout(lam, s[:, 0], z_mean.expand_as(z)), s).cpu())
    values = utilization_from_errors(torch.cat(act), torch.cat(const), horizons)
    roll, tf = [], []
    for _, f, s, z in inputs.windows():  # rollout
        roll.append(feature_errors(lam, f, rollout(lam, s[:, 0], z)).cpu())
        out = lam(f)
        tf.append((out.f_hat - out.f_next).pow(2).flatten(1).mean(-1).cpu())
    return {**values, **rollout_from_errors(torch.cat(roll), horizons), **teacher_forcing_from_errors(torch.cat(tf))}


@torch.no_grad()
def families_after(inputs: EvalInputs, horizons) -> dict[str, float]:
    """The registered `util` and `rollout` families' values, as `zoo.metrics.evaluate` runs them."""
    from zoo.metrics import family_config

    values = {}
    for name in ("util", "rollout"):
        entry, cfg = family_config(name, {"horizons": list(horizons)})
        values.update(entry.cls(inputs, cfg).values)
    return values


def max_difference(a: dict[str, float], b: dict[str, float]) -> float:
    """The largest |a - b| / max(|b|, 1e-12) over the keys (U, a percentage, compared absolutely / 100)."""
    if set(a) != set(b):
        raise AssertionError(f"bench eval: the two paths report different keys: {sorted(set(a) ^ set(b))}")
    def diff(k):
        return abs(a[k] - b[k]) / (100.0 if k.startswith("util/U@") else max(abs(b[k]), 1e-12))
    return max(diff(k) for k in a)


@dataclass
class Row:
    fdm: str
    params: int  # the FDM's
    windows: int
    frames: int  # per window
    before_s: list[float] = field(default_factory=list)  # each round's evaluation time
    after_s: list[float] = field(default_factory=list)
    before_rollout_s: list[float] = field(default_factory=list)  # of which inside the rollout calls
    after_rollout_s: list[float] = field(default_factory=list)
    difference: float = 0.0  # max_difference of the metric values, after vs before

    def per_1000(self, seconds: list[float]) -> float:
        return statistics.median(seconds) / self.windows * 1000 if seconds else float("nan")

    @property
    def ratio(self) -> float:
        return self.per_1000(self.before_s) / self.per_1000(self.after_s)

    @property
    def cap(self) -> float:
        """The speedup if the after path's rollouts took no time: before / (after - after's rollouts)."""
        return self.per_1000(self.before_s) / (self.per_1000(self.after_s) - self.per_1000(self.after_rollout_s))

    @property
    def rollout_ratio(self) -> float:
        return self.per_1000(self.before_rollout_s) / self.per_1000(self.after_rollout_s)


def _model(scale: str, fdm: str):
    from zoo.config import build_lam, load_config

    run = load_config(["preset=act_lam", f"scale={scale}", f"fdm={fdm}"])
    torch.manual_seed(0)
    lam = build_lam(run).eval()
    out = getattr(lam.fdm, "out", None)
    if out is not None:  # the zero-initialised head predicts ds_hat = 0, which would make the value check trivial
        torch.nn.init.normal_(out.weight, std=0.02)
    return lam


def measure(scale: str = "cpu", fdms=None, windows: int = 200, rounds: int = 3, chunk: int = 32,
            horizons=(1, 4, 8, 15), log=print) -> list[Row]:
    from zoo.config import groups

    fdms = list(fdms or groups("fdm"))
    unknown = [f for f in fdms if f not in groups("fdm")]
    if unknown:
        raise ConfigError(f"bench eval: unknown FDM(s) {', '.join(unknown)}; FDMs: {', '.join(groups('fdm'))}")
    if windows < 1 or rounds < 1:
        raise ConfigError("bench eval: --windows and --rounds must be >= 1")
    models, rows = [], []
    for fdm in fdms:
        lam = _model(scale, fdm)
        d = lam.dims
        gen = torch.Generator().manual_seed(0)
        feats = torch.randn(2 * windows, d.frames, d.patches, d.feat, generator=gen)
        models.append((lam, feats[:windows], feats[windows:]))
        rows.append(Row(fdm, sum(p.numel() for p in lam.fdm.parameters()), windows, d.frames))

    def run(k: int, path: str, n: int | None = None) -> tuple[float, float, dict[str, float]]:
        """(seconds, of which in rollouts, values) of one path on model k's first n windows (all: None)."""
        lam, test, train = models[k]
        inputs = EvalInputs(lam, test[:n], train[:n], chunk=chunk, device="cpu")  # fresh: nothing cached
        rollout = _Timed(reference_rollout if path == "before" else lam.rollout)
        if path == "after":
            lam.rollout = rollout  # an instance attribute over the method, removed below
        try:
            t0 = time.perf_counter()
            if path == "before":
                values = families_before(inputs, horizons, rollout)
            else:
                values = families_after(inputs, horizons)
            seconds = time.perf_counter() - t0
        finally:
            lam.__dict__.pop("rollout", None)
        return seconds, rollout.seconds, values

    for k in range(len(rows)):  # warm up: one chunk per model and path, untimed
        run(k, "before", chunk), run(k, "after", chunk)
    for r in range(rounds):
        for i in range(len(rows)):
            k, row = (i + r) % len(rows), rows[(i + r) % len(rows)]  # rotate: no model always after the same one
            values = {}
            for path in ("before", "after") if r % 2 == 0 else ("after", "before"):
                seconds, in_rollouts, values[path] = run(k, path)
                getattr(row, f"{path}_s").append(seconds)
                getattr(row, f"{path}_rollout_s").append(in_rollouts)
            row.difference = max(row.difference, max_difference(values["after"], values["before"]))
        log(f"[bench] round {r + 1}/{rounds}: " + ", ".join(
            f"{row.fdm} {row.before_s[-1]:.2f}s -> {row.after_s[-1]:.2f}s" for row in rows))
    return rows


def table(rows: list[Row]) -> str:
    header = ["fdm", "FDM params", "before s / 1000 windows", "after", "speedup", "in rollouts: before", "after",
              "speedup", "max value difference"]
    body = [[r.fdm, f"{r.params / 1e6:.3g}M", f"{r.per_1000(r.before_s):.1f}", f"{r.per_1000(r.after_s):.1f}",
             f"{r.ratio:.2f}x", f"{r.per_1000(r.before_rollout_s):.1f}", f"{r.per_1000(r.after_rollout_s):.1f}",
             f"{r.rollout_ratio:.1f}x", f"{r.difference:.1e}"] for r in rows]
    return markdown_table(header, body)


def report(rows: list[Row], scale: str, rounds: int, chunk: int = 32) -> str:
    worst = min(rows, key=lambda r: r.ratio)
    worst_rollout = min(rows, key=lambda r: r.rollout_ratio)
    frames = rows[0].frames
    lines = [
        (f"Measured by `zoo bench eval --scale {scale} --windows {rows[0].windows} --rounds {rounds} "
         f"--threads {torch.get_num_threads()}` at commit `{commit()}`."),
        f"Machine: {machine()}.",
        "",
        (f"The `util` and `rollout` families (horizons 1, 4, 8, 15) on {frames}-frame windows, each FDM config in "
         f"act_lam at scale={scale}, chunks of {chunk} windows, random features of the scale's window shape. "
         "Before: each rollout re-runs the FDM over the whole history at every step, and each window is rolled out "
         "three times (inferred z and mean z for util, inferred z again for rollout). After: `fdm.step` with cached "
         "temporal keys and values, the inferred-z and mean-z rollouts once per window, in one batch, shared by "
         "both families, and teacher forcing from the states and latents the rollouts computed (before: a second "
         f"whole forward). Seconds per 1000 windows, the median of {rounds} interleaved rounds: the whole evaluation "
         "of both families (latents, the mean latent, rollouts, decoding, teacher forcing), then the part spent "
         "inside the rollout calls, the work that differs most. The last column is the largest relative difference "
         "between the two paths' metric values (U compared absolutely, in percent / 100)."),
        "",
        table(rows),
        "",
        (f"- evaluation speedup >= {TARGET:.0f}x (issue 26): smallest {worst.ratio:.2f}x ({worst.fdm}): "
         f"{'met' if worst.ratio >= TARGET else f'missed by {TARGET - worst.ratio:.2f}x'}"),
        (f"- the rollouts alone: smallest speedup {worst_rollout.rollout_ratio:.1f}x ({worst_rollout.fdm}); outside "
         "them both paths do much the same work (latents, decoding, teacher forcing), which caps the whole "
         "evaluation's speedup even if rollouts cost nothing: before / (after - after's rollouts) = "
         f"{worst.cap:.1f}x for {worst.fdm}"),
    ]
    return "\n".join(lines)
