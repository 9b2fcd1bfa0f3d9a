"""The store's bottom layer: what every part of the zoo says to MLflow, named once.

tags: the zoo's tag keys and run roles; keys: metric keys as MLflow stores them; uri: which store, and where.
Everything above imports these modules; they import nothing from zoo but the root package (paths), so a layer can
use the vocabulary without climbing back up (tests/test_architecture.py). Kept empty: importing one module of the
package loads no other.
"""
