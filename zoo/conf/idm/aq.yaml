# @package idm
name: aq
scales:        # per-scale sizes; the dataclass defaults are the paper scale (Tab. 7, ~11.8M)
  tiny: {hidden: 16, heads: 2, head_dim: 8, queries: 2, conv_blocks: 1, conv_mult: 2.0,
         query_layers: 1, temporal_layers: 1, ffn_mult: 2.0}
  cpu: {hidden: 64, heads: 4, head_dim: 16, queries: 4, conv_blocks: 2, conv_mult: 2.0, ffn_mult: 2.0}
