"""`zoo import FOLDER`: a record folder loaded into the store."""
from __future__ import annotations

from pathlib import Path

from registry import ConfigError
from zoo.record.folder import read_export
from zoo.record.load import export_folders, import_export
from zoo.store.uri import check_server, resolve_uri


def main(folder: str, tracking_uri: str | None) -> int:
    exports = [read_export(f) for f in export_folders(Path(folder))]  # all checked before anything is written
    names = [e.parent for e in exports]
    if len(set(names)) < len(names):
        raise ConfigError(f"{folder} holds two exports of one sweep run (parent {max(names, key=names.count)}); "
                          "keep one")
    uri = resolve_uri(tracking_uri)
    check_server(uri)
    for export in exports:
        print(import_export(export, uri))
    return 0
