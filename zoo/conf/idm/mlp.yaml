# @package idm
# The minimal IDM of the learning ladder (docs/learning.md): per-patch linear on [s_t, Δs], flattened, MLP.
name: mlp
scales:
  tiny: {patch_dim: 4, hidden: 32}
  cpu: {patch_dim: 32, hidden: 512}
