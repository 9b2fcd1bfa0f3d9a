"""Metric keys as MLflow stores them."""


def metric_key(name: str) -> str:
    """MLflow forbids '@' in metric names: docs/design.md's `util/U@8` is logged as `util/U_8`."""
    return name.replace("@", "_")
