# @package data
# The shapes world with every nuisance knob on: distractor sprites, background texture and colour drift, lighting
# flicker, camera jitter. Same actions and trajectories as `shapes` for the same seed. Dial single knobs with
# data.knobs.<knob>=value (e.g. data.knobs.distractors=0).
defaults:
  - shapes
  - _self_
name: shapes_nuisance
variant: nuisance
