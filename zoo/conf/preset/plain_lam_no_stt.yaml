# @package _global_
# PlainLAM w/o STT. 67.3M trainable.
defaults:
  - override /processor: none
  - override /idm: deepconv
  - override /fdm: dila
preset: plain_lam_no_stt
