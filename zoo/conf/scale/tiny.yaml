# @package _global_
# Seconds-long runs for tests and CI.
scale: tiny
dims: {feat: 32, state: 16, latent: 16, grid: 4, frames: 4}
train: {steps: 20, batch_size: 4, val_every: 10}
