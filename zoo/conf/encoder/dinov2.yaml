# @package encoder
# The paper's encoder. Needs local weights: encoder.model=/path/to/dinov2-base (a save_pretrained folder).
name: dinov2
model: facebook/dinov2-base
