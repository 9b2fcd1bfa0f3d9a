# @package _global_
# Seconds-long runs for tests and CI.
scale: tiny
dims: {feat: 32, state: 16, latent: 16, grid: 4, frames: 4}
train: {steps: 20, batch_size: 4, val_every: 10}
data: {image_size: 32, episodes: 12, length: 16, split: [0.5, 0.25, 0.25], windows: {train: 48, val: 16, test: 16}}
eval:
  windows: 16
  planning: {episodes: 2, steps: 3, adapter: {epochs: 2, trajectories: 8}, finetune: {steps: 3},
             mppi: {horizon: 2, samples: 8}}
