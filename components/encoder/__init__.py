"""encoder components; importing this package registers them."""
from components.encoder import dinov2, patch  # noqa: F401
