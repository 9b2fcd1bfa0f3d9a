"""fdm components; importing this package registers them."""
from components.fdm import adaln, add, at, concat, conv, xattn  # noqa: F401
