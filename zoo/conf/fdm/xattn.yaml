# @package fdm
name: xattn
tokens: 4      # action tokens z_t is projected into (the cross-attention's keys and values)
scales:        # per-scale sizes; the dataclass defaults are the paper scale (shared backbone, ~17.2M)
  tiny: {hidden: 16, depth: 1, heads: 2, head_dim: 8, ffn_mult: 2.0}
  cpu: {hidden: 64, depth: 2, heads: 4, head_dim: 16}
