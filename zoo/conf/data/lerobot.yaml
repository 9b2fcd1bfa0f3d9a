# @package data
# A local LeRobot-format dataset (meta/info.json, data/*.parquet, videos/*.mp4; v2.x or v3.x), read with pyarrow and
# PyAV; `action` and `observation.state` become actions and states.
name: lerobot
source: lerobot
path: null                   # required: data.path=/your/folder
image_size: 64
crop: center
camera: null                 # the video/image feature, e.g. observation.image; null = the first
action_range: null
cut: null
limit: null
windows: {train: 8000, val: 1000, test: 1000, stride: 1}
split: null
split_seed: 0
verify: true
cache_dir: null
