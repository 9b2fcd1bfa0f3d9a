# @package data
# Push-T generated locally with gym-pusht (pymunk + headless pygame) and a scripted exploratory policy.
# Actions: absolute targets (0..512) or deltas from the agent (+-40); both scaled to [-1,1] in the windows.
name: pusht
source: pusht
path: null
seed: 0
episodes: 300
length: 32
image_size: 64
action: absolute             # absolute | delta
windows: {train: 8000, val: 1000, test: 1000, stride: 1}
split: null
split_seed: 0
verify: true
cache_dir: null
