"""`zoo ui` in a real browser: a tiny sweep's store, the MLflow UI, headless Chromium, a screenshot."""
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import yaml

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")


def _browser():
    if not (CHROMIUM and DRIVER):
        message = "needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)"
        if os.environ.get("CI"):
            pytest.fail(message)  # .ci/run installs them: missing there is a broken CI, not a skip
        pytest.skip(message)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1600,900"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(DRIVER), options=options)


def _wait_for_text(driver, texts, timeout=90):
    """The rendered page's DOM text once it holds all `texts` (scrolled-away table rows count)."""
    deadline = time.time() + timeout
    body = ""
    while time.time() < deadline:
        body = driver.execute_script("return document.body.textContent")
        if all(t in body for t in texts):
            return body
        time.sleep(1)
    raise AssertionError(f"{[t for t in texts if t not in body]} never appeared; the page showed: {body[:800]}")


@pytest.mark.slow
def test_zoo_ui_shows_the_sweep_in_chromium(tmp_path):
    driver = _browser()
    from zoo.sweep.run import run

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    sweep = tmp_path / "ui_demo.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "ui_demo", "grid": {"fdm": ["add", "at"]}, "report": {"metrics": ["util/U@1"]},
        "base": {"preset": "act_lam", "scale": "tiny", "data": "shapes",
                 "overrides": ["eval.metrics=[util]", "train.steps=4", "train.val_every=2", "train.ckpt_every=4"]}}))
    assert run(str(sweep), tracking_uri=uri) == 0

    server = subprocess.Popen([sys.executable, "-m", "zoo.cli", "ui", "--tracking-uri", uri], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        urls = []
        deadline = time.time() + 180
        while len(urls) < 2 and time.time() < deadline:
            line = server.stdout.readline()
            assert line or server.poll() is None, "zoo ui exited before printing its URLs"
            if line.strip().startswith("http://127.0.0.1:"):
                urls.append(line.strip())
        grouped, side_by_side = urls
        assert "viewStateShareKey=ui_demo" in grouped

        import mlflow

        children = {r.info.run_name: r.data.metrics for r in mlflow.MlflowClient(uri).search_runs(
            ["1"], "tags.`zoo.role` = 'trial'")}
        value = repr(children['fdm=add']['util/U_1'])[:6]  # the UI shows the full float, cut to fit the cell

        driver.get(grouped)
        body = _wait_for_text(driver, ["fdm=add", "fdm=at", "util/U_1", "val/rec_loss", "Group: add", value])
        ARTIFACTS.mkdir(exist_ok=True)
        driver.save_screenshot(str(ARTIFACTS / "mlflow_ui_sweep.png"))
        assert "sweep ui_demo" not in body.split("Group: add")[0]  # the parent is not mixed in with the groups

        driver.get(side_by_side)
        _wait_for_text(driver, ["Comparing 2 Runs", "fdm=add", "fdm=at", "util/U_1"])
        driver.save_screenshot(str(ARTIFACTS / "mlflow_ui_compare.png"))
    finally:
        driver.quit()
        os.killpg(server.pid, signal.SIGINT)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
    with pytest.raises(OSError):  # the server is gone
        urllib.request.urlopen(grouped.split("/#")[0] + "/health", timeout=2)
    assert (ARTIFACTS / "mlflow_ui_sweep.png").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_zoo_ui_stopped_by_a_signal_stops_its_server(tmp_path, sig):
    from zoo.commands.ui import free_port

    port = free_port()
    ui = subprocess.Popen([sys.executable, "-m", "zoo.cli", "ui", "--port", str(port), "--tracking-uri",
                           f"sqlite:///{tmp_path / 'mlflow.db'}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True)
    deadline = time.time() + 120
    while True:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2):
                break
        except OSError:
            assert time.time() < deadline and ui.poll() is None, "the UI did not start"
            time.sleep(0.5)
    ui.send_signal(sig)
    ui.wait(timeout=30)
    deadline = time.time() + 20
    while True:  # nothing listens on the port any more: the server's whole group is gone
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2):
                pass
        except OSError:
            break
        assert time.time() < deadline, "the MLflow server outlived zoo ui"
        time.sleep(0.5)
