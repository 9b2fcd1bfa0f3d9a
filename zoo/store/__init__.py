"""The store's bottom layer: what every part of the zoo says to MLflow, named once.

tags: the zoo's tag keys and run roles; keys: metric keys as MLflow stores them; names: trial names; uri: which
store, and where; backend: the store made once; runs: every kind of run created, reopened and logged into; tracker:
what training logs into; sweeps: a sweep read back.
Everything above imports these modules; they import nothing from zoo but the root package (paths) and zoo.plugins
(the plugins to log on each run), so a layer can
use the vocabulary without climbing back up (tests/test_architecture.py). Kept empty: importing one module of the
package loads no other.
"""
