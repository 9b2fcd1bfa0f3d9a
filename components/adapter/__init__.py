"""adapter components; importing this package registers them."""
from components.adapter import identity, mlp  # noqa: F401
