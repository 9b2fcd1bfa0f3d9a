# @package fdm
name: adaln
variant: adaln # adaln (adaLN scale/shift/gate on every sublayer) | dila (DiLA's FDM; see fdm/dila.yaml)
scales:        # per-scale sizes; the dataclass defaults are the paper scale (shared backbone, ~19.1M)
  tiny: {hidden: 16, depth: 1, heads: 2, head_dim: 8, ffn_mult: 2.0}
  cpu: {hidden: 64, depth: 2, heads: 4, head_dim: 16}
