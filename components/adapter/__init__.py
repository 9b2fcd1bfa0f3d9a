"""adapter components; importing this package registers them."""
from components.adapter import mlp  # noqa: F401
