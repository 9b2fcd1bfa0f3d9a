# @package _global_
# PlainLAM w/o STT. 67.3M trainable.
defaults:
  - override /processor: none
  - override /idm: deepconv
  - override /fdm: dila
  - override /loss: dila   # the PlainLAM rows are DiLA minus its content pathway, trained the DiLA way
preset: plain_lam_no_stt
