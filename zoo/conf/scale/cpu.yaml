# @package _global_
# A real run on 2 CPU cores in minutes.
scale: cpu
dims: {feat: 128, state: 32, latent: 32, grid: 8, frames: 16}   # 16 frames: rollouts to h=15
train: {steps: 600, batch_size: 8, lr: 1.0e-3, val_every: 200, ckpt_every: 200}
data: {image_size: 64, episodes: 300, length: 32, windows: {train: 4000, val: 500, test: 500}}
eval:
  planning: {episodes: 10, adapter: {epochs: 20}, finetune: {steps: 150}, mppi: {samples: 32}}   # ~5 min a model
