"""Sweeps: YAML spec (spec.py), Ray Tune runner (run.py), the driver's MLflow callback (callback.py)."""
