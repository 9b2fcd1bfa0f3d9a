# @package data
# A folder of frame images (one episode), or a folder of such folders (one episode each); natural sort order.
name: images
source: images
path: null                   # required: data.path=/your/folder
image_size: 64
crop: center
cut: null
limit: null
windows: {train: 8000, val: 1000, test: 1000, stride: 1}
split: null
split_seed: 0
verify: true
cache_dir: null
