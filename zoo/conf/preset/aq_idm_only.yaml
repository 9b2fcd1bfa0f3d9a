# @package _global_
# AQ-IDM only (Tab. 15): AQ-IDM with DiLA's FDM. 44.7M trainable.
defaults:
  - override /processor: none
  - override /idm: aq
  - override /fdm: dila
preset: aq_idm_only
