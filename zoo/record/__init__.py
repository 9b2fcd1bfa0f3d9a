"""The record: a finished sweep exported from an MLflow store to a folder of text files, and imported into any store.

`zoo export SWEEP` (zoo.record.export) writes the folder; `zoo import DIR` (zoo.record.load) loads it, validated
whole before anything is written; zoo.record.folder is the format both share; zoo.record.sources reads the project's
record (`results/`) beside the store for `zoo results`.
"""
