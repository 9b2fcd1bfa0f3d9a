# @package decoder
name: initial_frame_fusion
scales:
  tiny: {hidden: 16, structure_depth: 1, blocks: 1, heads: 2, head_dim: 8, ffn_mult: 2.0}
  cpu: {hidden: 64, structure_depth: 1, blocks: 2, heads: 4, head_dim: 16, ffn_mult: 2.0}
