# @package processor
name: stt
scales:        # per-scale sizes; the dataclass defaults are the paper scale (DiLA code, ~50.5M at D=768)
  tiny: {spatial_layers: 1, temporal_layers: 1, heads: 2, head_dim: 8, ffn_mult: 2.0}
  cpu: {spatial_layers: 1, temporal_layers: 1, heads: 4, head_dim: 32}
