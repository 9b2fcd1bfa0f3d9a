"""A local `zoo sweep` starts a private Ray cluster: every process it starts listens on loopback only, unless
ZOO_RAY_BIND=all, which says so in one line."""
import ipaddress
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from registry import ConfigError
from zoo.sweep import cluster

ROOT = Path(__file__).resolve().parents[1]

# The sweep's own ray.init (zoo/sweep/cluster.py, what zoo/sweep/run.py calls), one task to start a worker, then every
# TCP listener of this process and its descendants: GCS, raylet, the agents, the workers.
LISTENERS = """
import json, os, psutil, ray
from zoo.sweep import cluster
cluster.init(None)
ray.get(ray.remote(lambda: os.getpid()).remote())
me = psutil.Process()
found = []
for p in [me, *me.children(recursive=True)]:
    try:
        found += [[p.name(), c.laddr.ip, c.laddr.port] for c in p.net_connections(kind="inet")
                  if c.status == psutil.CONN_LISTEN]
    except psutil.NoSuchProcess:
        pass
ray.shutdown()
print("LISTENERS " + json.dumps(found))
"""


def _listeners(tmp_path, **env) -> tuple[list, str]:
    environ = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", cluster.BIND_ENV, cluster.SINGLE_NODE_ENV)}
    done = subprocess.run([sys.executable, "-c", LISTENERS], capture_output=True, text=True, timeout=180,
                          env={**environ, "ZOO_HOME": str(tmp_path), "PYTHONPATH": str(ROOT), **env}, check=False)
    line = next((x for x in done.stdout.splitlines() if x.startswith("LISTENERS ")), None)
    assert line, done.stdout[-2000:] + done.stderr[-3000:]
    return json.loads(line.split(" ", 1)[1]), done.stderr


def _loopback(ip: str) -> bool:
    address = ipaddress.ip_address(ip.split("%")[0])
    return address.is_loopback or bool(getattr(address, "ipv4_mapped", None) and address.ipv4_mapped.is_loopback)


def test_a_local_cluster_listens_on_loopback_only(tmp_path):
    found, err = _listeners(tmp_path)
    names = {name for name, _, _ in found}
    assert {"gcs_server", "raylet"} <= names, found  # the servers Ray starts were seen, so the check means something
    exposed = [x for x in found if not _loopback(x[1])]
    assert not exposed, f"listening beyond loopback: {exposed}"
    assert "warning" not in err.lower() or cluster.BIND_ENV not in err


def test_bind_all_is_named_warned_once_and_really_opens_the_ports(tmp_path):
    from ray._private import services

    if _loopback(services.node_ip_address_from_perspective()):
        pytest.skip("this machine has no address beyond loopback: nothing to open")
    found, err = _listeners(tmp_path, **{cluster.BIND_ENV: "all"})
    assert [x for x in found if not _loopback(x[1])], found  # the loopback test above would have caught these
    warned = [line for line in err.splitlines() if f"{cluster.BIND_ENV}=all" in line]
    assert len(warned) == 1 and warned[0].startswith("zoo: warning:"), err[-2000:]


def test_joining_a_cluster_is_left_as_it_was(monkeypatch):
    monkeypatch.setenv(cluster.BIND_ENV, "")
    assert cluster.loopback_only(None)
    assert not cluster.loopback_only("127.0.0.1:6379")
    monkeypatch.setenv("RAY_ADDRESS", "auto")
    assert not cluster.loopback_only(None)
    monkeypatch.delenv("RAY_ADDRESS")
    monkeypatch.setenv(cluster.BIND_ENV, "everywhere")
    with pytest.raises(ConfigError, match="ZOO_RAY_BIND=everywhere: use 'all'"):
        cluster.loopback_only(None)


def test_a_sweep_in_a_process_where_ray_is_already_initialised_is_one_line(monkeypatch):
    import ray

    monkeypatch.setattr(ray, "is_initialized", lambda: True)  # as after a notebook's own ray.init()
    with pytest.raises(ConfigError, match=r"already initialised in this process .* call ray.shutdown\(\) first"):
        cluster.init(None)
