"""idm components; importing this package registers them."""
from components.idm import aq, deepconv, mformer, mlp  # noqa: F401
