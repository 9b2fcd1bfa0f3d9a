"""bottleneck components; importing this package registers them."""
from components.bottleneck import kl, none, norm, vq  # noqa: F401
