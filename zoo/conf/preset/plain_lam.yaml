# @package _global_
# PlainLAM: DiLA minus its content pathway (STT, DeepConv IDM, DiLA FDM). 118.4M trainable.
defaults:
  - override /processor: stt
  - override /idm: deepconv
  - override /fdm: dila
  - override /loss: dila   # the PlainLAM rows are DiLA minus its content pathway, trained the DiLA way
preset: plain_lam
