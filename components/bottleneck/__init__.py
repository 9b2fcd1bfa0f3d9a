"""bottleneck components; importing this package registers them."""
from components.bottleneck import kl, none, vq  # noqa: F401
