# @package data
# A folder of videos (mp4, webm, mkv, mov, avi; recursive), one episode per file; no actions.
# Ingested once into <root>/.cache/data, keyed by the folder's file listing (names, sizes, mtimes).
name: videos
source: videos
path: null                   # required: data.path=/your/folder
image_size: 64
crop: center                 # center | resize
every: 1                     # keep every k-th frame
cut: null                    # cut long videos into episodes of this many frames (needed to split few videos)
limit: null
windows: {train: 8000, val: 1000, test: 1000, stride: 1}
split: null
split_seed: 0
verify: true
cache_dir: null
