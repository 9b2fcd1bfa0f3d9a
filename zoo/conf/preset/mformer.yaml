# @package _global_
# MFormer: PlainLAM w/o STT with CoMo's Motion Q-Former IDM. 39.9M trainable.
defaults:
  - override /processor: none
  - override /idm: mformer
  - override /fdm: dila
  - override /loss: dila   # the PlainLAM rows are DiLA minus its content pathway, trained the DiLA way
preset: mformer
