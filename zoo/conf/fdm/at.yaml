# @package fdm
name: at
gate_init: -1.0   # g_l at init (public config action_gate_init); sigmoid(-1) ~ 0.27
scales:        # per-scale sizes; the dataclass defaults are the paper scale (Tab. 7, ~18.3M)
  tiny: {hidden: 16, depth: 1, heads: 2, head_dim: 8, ffn_mult: 2.0, action_ffn_mult: 1.0}
  cpu: {hidden: 64, depth: 2, heads: 4, head_dim: 16}
