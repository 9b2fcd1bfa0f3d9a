"""The one error type of the data package."""
from __future__ import annotations

import logging

log = logging.getLogger("zoo.data")


class DataError(ValueError):
    """Bad input data. The message is one line: the file, the problem, and the fix."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))  # one line, whatever the parts contained
