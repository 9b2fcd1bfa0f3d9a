# @package _global_
# The paper's dimensions (Tab. 7, App. A.2): DINOv2-B features, 16x16 patches, 16-frame clips. GPU.
scale: paper
dims: {feat: 768, state: 128, latent: 256, grid: 16, frames: 16}
train: {steps: 50000, batch_size: 16, lr: 1.0e-4, val_every: 1000}
data: {image_size: 256, windows: {train: 8000, val: 1000, test: 1000}}
