# @package idm
name: mformer
input: difference   # CoMo's [s_t, s_{t+1} - s_t], the paper's MFormer (its Motion Q-Former); pair: Moto's [s_t, s_{t+1}], which cannot fit the action even when trained on it (benchmarks/supervised_idm.py, docs/learning.md)
scales:        # per-scale sizes; the dataclass defaults are the paper scale (~8.3M)
  tiny: {hidden: 16, depth: 1, heads: 2, head_dim: 8, ffn_mult: 2.0, queries: 2}
  cpu: {hidden: 48, depth: 2, heads: 4, head_dim: 12, ffn_mult: 2.0, queries: 4}
