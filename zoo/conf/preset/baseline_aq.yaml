# @package _global_
# Baseline w/ AQ-IDM (Tab. B.1).
defaults:
  - override /processor: none
  - override /idm: aq
  - override /fdm: dila
preset: baseline_aq
