# @package fdm
# "The FDM used in DiLA": zero-init FiLM on the FFNs + the action appended as a token, DiLA's own small sizes.
name: adaln
variant: dila
scales:        # per-scale sizes; paper = DiLA's FDM (hidden 256, depth 4, 8 heads x 32, ~7.6M)
  tiny: {hidden: 16, depth: 1, heads: 2, head_dim: 8, ffn_mult: 2.0}
  cpu: {hidden: 48, depth: 2, heads: 4, head_dim: 12}
  paper: {hidden: 256, depth: 4, heads: 8, head_dim: 32}
