# @package _global_
# Baseline w/ AT-FDM (Tab. B.1).
defaults:
  - override /processor: none
  - override /idm: deepconv
  - override /fdm: at
preset: baseline_at
