"""Metric keys as MLflow stores them, and back."""
import re

HORIZON_FAMILIES = ("util/", "rollout/", "video/")  # the families that name a horizon with `@h`


def metric_key(name: str) -> str:
    """MLflow forbids '@' in metric names: docs/design.md's `util/U@8` is logged as `util/U_8`."""
    return name.replace("@", "_")


def metric_name(key: str) -> str:
    """The name a reader knows for a stored key: `util/U_8` -> `util/U@8`, `rollout/mse_4_std` -> `rollout/mse@4_std`."""
    if "@" in key or not key.startswith(HORIZON_FAMILIES):
        return key
    return re.sub(r"_(\d+)(?=(_std)?$)", r"@\1", key)
