"""Golden outputs: `zoo table`, `zoo report` and `zoo results` on a fixed store, byte for byte.

The store holds two made-up sweeps (a utilization table with paper values and claims, rows at chance among them, and
a mismatch sweep across presets). Run ids, times and figure bytes differ per store and machine, so they are
replaced by placeholders before the comparison. A deliberate change of output: `ZOO_UPDATE_GOLDEN=1 pytest tests/test_golden.py`
rewrites the files in tests/golden/, and the diff goes in the commit.
"""
import os
import re
from pathlib import Path

import numpy as np
import pytest

from zoo.cli import main as zoo
from zoo.metrics.spectrum import spectrum_figure
from zoo.store.backend import init_store

GOLDEN = Path(__file__).parent / "golden"

FDMS = {"at": (41.0, 20.0, 0.20), "adaln": (30.0, 12.0, 0.25), "add": (8.0, 2.0, 0.32)}
UTIL = {f"fdm={f} seed={s}": {"util/U_1": u1 + 2 * s, "util/U_8": u8 + s, "util/U_8_mean_z": 1.0 + s,
                              "rollout/mse_8": mse - s / 100, "probe/r2": 0.5 + s / 20 if f != "add" else 0.01,
                              "probe/r2_random_idm": 0.02, "probe/mse": 0.4 - s / 50, "val/rec_loss": 1.0 + s / 10}
        for f, (u1, u8, mse) in FDMS.items() for s in range(3)}
UTIL_REPORT = {"table": "FDM conditioning", "metrics": ["util/U@1", "util/U@8", "rollout/mse@8", "probe/r2"],
               "paper": {"source": "Tab. 5", "values": {"at": {"util/U@8": 46.3}, "adaln": {"util/U@8": 30.0}}},
               "claims": ["at > adaln on util/U@8", "at > add on util/U@1", "adaln > add on probe/r2"]}

PRESETS = ["plain_lam", "baseline", "act_lam"]
MISMATCH = {f"preset={p} seed={s}": {"val/rec_loss": 1.0 + i / 3 + s / 10, "val/grid_loss": 0.5 - i / 10,
                                     "probe/mse": 0.3 - i / 20 + s / 100, "probe/r2": 0.3 + i / 5,
                                     "probe/r2_random_idm": 0.0, "util/U_8": 10.0 + 10 * i + s,
                                     "rollout/mse_8": 0.2 + s / 50}
            for i, p in enumerate(PRESETS) for s in range(3)}
MISMATCH_REPORT = {"table": "mismatch", "metrics": ["val/rec_loss", "val/grid_loss", "probe/mse", "util/U@8"],
                   "claims": ["plain_lam < act_lam on val/rec_loss", "act_lam < plain_lam on val/grid_loss"]}
CURVES = {n: {"val/rec_loss": [(10, 3.0), (20, 2.0), (30, m["val/rec_loss"])]} for n, m in MISMATCH.items()}


@pytest.fixture(scope="module")
def store(tmp_path_factory, log_sweep):
    uri = f"sqlite:///{tmp_path_factory.mktemp('golden') / 'mlflow.db'}"
    init_store(uri)
    log_sweep(uri, "fdm_conditioning", UTIL, UTIL_REPORT)
    figure = spectrum_figure({"lam": np.random.default_rng(0).normal(size=(40, 8))})
    log_sweep(uri, "mismatch", MISMATCH, MISMATCH_REPORT, CURVES, {"preset=act_lam seed=0": {"spectrum.png": figure}},
               tags={n: {"preset": n.split()[0].split("=")[1]} for n in MISMATCH})
    return uri


def _normalised(text: str) -> str:
    # a figure's bytes follow the machine's fonts and freetype: the page's structure is what is compared
    text = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "data:image/png;base64,PNG", text)
    text = re.sub(r"\b[0-9a-f]{32}\b", "RUN_ID", text)
    text = re.sub(r"\d{4}-\d{2}-\d{2}[ T]\d{2}:\d{2}(:\d{2})?( UTC)?", "DATE", text)
    text = re.sub(r"wall time \d+\.\d min", "wall time N min", text)  # the fake sweeps' real seconds, load-dependent
    return re.sub(r"sqlite:///\S+?mlflow\.db", "STORE", text)


def _check(name: str, text: str) -> None:
    path = GOLDEN / name
    text = _normalised(text)
    if os.environ.get("ZOO_UPDATE_GOLDEN"):
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
    assert path.exists(), f"{path} missing: run with ZOO_UPDATE_GOLDEN=1 to write it"
    assert text == path.read_text(), f"{name} differs from its golden file; ZOO_UPDATE_GOLDEN=1 rewrites it"


@pytest.mark.parametrize("fmt", ["markdown", "latex", "csv"])
def test_table(store, fmt, tmp_path, capsys):
    out = tmp_path / f"t.{ {'markdown': 'md', 'latex': 'tex', 'csv': 'csv'}[fmt]}"
    for sweep in ("fdm_conditioning", "mismatch"):
        assert zoo(["table", sweep, "--tracking-uri", store, "--out", str(out)]) == 0
        _check(f"table_{sweep}.{out.suffix[1:]}", out.read_text())
    capsys.readouterr()


@pytest.mark.parametrize("sweep", ["fdm_conditioning", "mismatch"])
def test_report(store, sweep, tmp_path, capsys):
    page = tmp_path / "r.html"
    assert zoo(["report", sweep, "--tracking-uri", store, "--out", str(page)]) == 0
    _check(f"report_{sweep}.html", page.read_text())
    _check(f"report_{sweep}.stdout", capsys.readouterr().out.replace(str(tmp_path), "TMP"))


def test_results(store, tmp_path, capsys):
    out = tmp_path / "RESULTS.md"
    assert zoo(["results", "--tracking-uri", store, "--out", str(out)]) == 0
    _check("RESULTS.md", out.read_text().replace(str(tmp_path), "TMP"))
    _check("results.stdout", capsys.readouterr().out.replace(str(tmp_path), "TMP"))
