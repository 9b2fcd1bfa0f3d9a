# @package _global_
# A real run on 2 CPU cores in minutes.
defaults:
  - override /bottleneck: norm   # standardised z: without it AQ-IDM's latent collapses in this budget (docs/learning.md)
scale: cpu
dims: {feat: 128, state: 32, latent: 32, grid: 8, frames: 16}   # 16 frames: rollouts to h=15
# 1000 steps at lr 3e-4: every row of Tab. 8 clears its random IDM by 0.3 on every seed (18 of 18, probe R²
# 0.51-0.98; one Baseline seed plateaus at 0.51); at 1e-3 one seed per DeepConv row stayed at chance and the learned
# ones plateaued near 0.5 (docs/learning.md, "What makes each Tab. 8 row learn")
train: {steps: 1000, batch_size: 8, lr: 3.0e-4, val_every: 200, ckpt_every: 200}
# L_rec per frame, not per patch token, for every row: per-token L2 holds the DeepConv rows at chance in this budget
# (Baseline 0.004 against its random IDM's 0.018; with frame_l2 0.465 against 0.003: docs/learning.md)
loss: {rec: frame_l2}
data: {image_size: 64, episodes: 400, length: 32, split: [0.7, 0.1, 0.2], windows: {train: 4000, val: 500, test: 1000}}
eval:
  windows: 1000   # test windows for the probe, utilization and rollouts, from 80 held-out episodes
  planning: {episodes: 10, adapter: {epochs: 20}, finetune: {steps: 150}, mppi: {samples: 32}}   # ~5 min a model
