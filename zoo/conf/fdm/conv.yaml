# @package fdm
# The minimal FDM of the learning ladder (docs/learning.md): [s_t, z_t] per patch, 3x3 convs, no temporal context.
name: conv
scales:
  tiny: {hidden: 16}
  cpu: {hidden: 128}
