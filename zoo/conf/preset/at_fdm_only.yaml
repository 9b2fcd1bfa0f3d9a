# @package _global_
# AT-FDM only (Tab. 15): DeepConv IDM with AT-FDM. 78.7M trainable.
defaults:
  - override /processor: none
  - override /idm: deepconv
  - override /fdm: at
preset: at_fdm_only
