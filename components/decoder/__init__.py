"""decoder components; importing this package registers them."""
from components.decoder import identity, initial_frame_fusion  # noqa: F401
