# @package _global_
# ACT-LAM (paper): no STT, AQ-IDM, AT-FDM, initial-frame fusion decoder. 54.6M trainable.
defaults:
  - override /processor: none
  - override /idm: aq
  - override /fdm: at
preset: act_lam
