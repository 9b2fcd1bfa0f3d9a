"""processor components; importing this package registers them."""
from components.processor import none, stt  # noqa: F401
