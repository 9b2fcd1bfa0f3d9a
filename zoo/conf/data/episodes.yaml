# @package data
# A folder of episode files (.npz, or .h5/.hdf5 with h5py): frames (L,H,W,3) or (L,3,H,W) uint8, optional actions
# (L-1,A) or (L,A); other per-frame arrays are kept as states. Actions are scaled to [-1,1] by action_range.
name: episodes
source: episodes
path: null                   # required: data.path=/your/folder
image_size: 64
crop: center
keys: {frames: frames, actions: actions}
action_range: null           # [low, high] (scalars or per-dim lists); null = the data's min..max
cut: null
limit: null
windows: {train: 8000, val: 1000, test: 1000, stride: 1}
split: null
split_seed: 0
verify: true
cache_dir: null
