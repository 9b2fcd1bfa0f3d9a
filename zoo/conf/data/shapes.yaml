# @package data
# The built-in procedural world (zoo/data/world.py): an agent pushes a block; true actions and states are stored.
# data.path null generates it on demand into <root>/.cache/data/<name>-<params hash>, once.
# Scales override image_size, episodes, length and windows.
name: shapes
source: shapes
path: null
seed: 0                      # the dataset's content; the same for every trial
episodes: 300
length: 32                   # frames per episode
image_size: 64
variant: clean               # clean | mild | medium | strong | nuisance (the levels: zoo/data/world.py)
knobs: {distractors: null, texture: null, color_drift: null, flicker: null, jitter: null}   # null = the variant's
action_mode: continuous      # continuous | discrete (4 directions)
action: null                 # the action space windows expose (shapes: velocity)
windows: {train: 8000, val: 1000, test: 1000, stride: 1}
split: null                  # episode fractions [train, val, test]; null = in proportion to the window counts
split_seed: 0                # null = the trial seed
verify: true
cache_dir: null
