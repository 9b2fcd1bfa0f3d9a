# @package _global_
# Baseline: the IDM and FDM used in DiLA (DeepConv IDM, DiLA's AdaLN FDM), no STT.
defaults:
  - override /processor: none
  - override /idm: deepconv
  - override /fdm: dila
preset: baseline
