# @package data
# The shapes world at the nuisance level 'strong' (zoo/data/world.py VARIANTS; docs/learning.md has its raw-Δf ceiling
# and the minimal LAM's probe). data=shapes_nuisance is the hard level.
defaults:
  - shapes
  - _self_
name: shapes_nuisance_strong
variant: strong
