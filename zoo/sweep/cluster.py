"""The Ray cluster a sweep runs on: an existing one it joins (--address, RAY_ADDRESS), or a local one it starts.

A local cluster is private: every Ray process (GCS, raylet, workers, the runtime-env agent) listens on 127.0.0.1
only, so nothing off this machine can reach it even with Ray's token auth turned off (RAY_AUTH_MODE=disabled). Ray
binds its servers to the node's IP; on Linux that is the address other hosts reach, and Ray's single-node mode (its
default on macOS and Windows, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0) makes it 127.0.0.1. Token auth is left as the user
set it (on by default in Ray 2.61). ZOO_RAY_BIND=all keeps Ray's own choice, for a local head that other nodes join.
"""
from __future__ import annotations

import os
import sys

from registry import ConfigError

BIND_ENV = "ZOO_RAY_BIND"  # "all": the local cluster listens on the node's address, not only 127.0.0.1
SINGLE_NODE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # Ray's name; "0": a one-node cluster, on loopback


def joining(address: str | None) -> str | None:
    return address or os.environ.get("RAY_ADDRESS")


def loopback_only(address: str | None) -> bool:
    """Whether a sweep with this --address starts its cluster on 127.0.0.1 only."""
    if joining(address):
        return False
    bind = os.environ.get(BIND_ENV, "")
    if bind not in ("", "all", "loopback"):
        raise ConfigError(f"{BIND_ENV}={bind}: use 'all' (listen on this node's address, for nodes that join it) "
                          "or leave it unset (127.0.0.1 only)")
    return bind != "all"


def _single_node(on: bool) -> None:
    """Ray reads the mode once at import, in its constants, and its workers read the environment they inherit."""
    from ray._private import ray_constants

    if on:
        os.environ[SINGLE_NODE_ENV] = "0"
    elif os.environ.get(SINGLE_NODE_ENV) == "0":
        del os.environ[SINGLE_NODE_ENV]  # a cluster to join is multi-node, whatever an earlier local sweep set
    ray_constants.ENABLE_RAY_CLUSTER = ray_constants.env_bool(SINGLE_NODE_ENV, not ray_constants.IS_WINDOWS_OR_OSX)


def init(address: str | None) -> None:
    """ray.init for a sweep: join the cluster named, or start a local one with every CPU, private unless opted out."""
    import ray

    if ray.is_initialized():  # a notebook's own ray.init(): Ray's "called ray.init twice" is no hint at the fix
        raise ConfigError("Ray is already initialised in this process (an earlier ray.init()): call ray.shutdown() "
                          "first; for a cluster of your own, start it with `ray start --head` and pass its --address")
    private = loopback_only(address)
    if not joining(address) and not private:
        print(f"zoo: warning: {BIND_ENV}=all: the local Ray cluster listens on this node's network address, open "
              "to every host that reaches it unless Ray's token auth (RAY_AUTH_MODE) guards it", file=sys.stderr)
    _single_node(private)
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 **({} if joining(address) else {"num_cpus": os.cpu_count()}))  # a cluster sets its own resources
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise ConfigError(f"cannot join the Ray cluster at {joining(address)}: {str(err).strip().splitlines()[0]}; "
                          "check --address / RAY_ADDRESS (`ray status` on the head node)") from None
