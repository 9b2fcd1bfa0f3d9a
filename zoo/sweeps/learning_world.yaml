# The learning ladder's second half (docs/learning.md): the cpu default act_lam (standardised z) on the built-in
# world with every nuisance on, and two candidate fixes (single knobs: docs/learning.md).
#   zoo sweep learning_world            # 4 rungs x 1 seed, ~12 min on 2 cores
name: learning_world
description: act_lam (cpu scale) on the shapes world, nuisance knobs, probed on held-out episodes.
base:
  preset: act_lam
  scale: cpu
  data: shapes_nuisance
  overrides: ["eval.metrics=[probe,spectrum]", train.steps=500, train.val_every=250, train.ckpt_every=250]
grid:
  world:
    - {name: clean+cov, data: shapes, loss.lambda_c: 0.1}   # clean without it: learning_ladder's act_lam rung
    - {name: nuisance}
    - {name: nuisance+rec_frame_l2, loss.rec: frame_l2}
    - {name: nuisance+cov, loss.lambda_c: 0.1}
  seed: [0]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: act_lam on the nuisance world (docs/learning.md)
  metrics: [probe/r2, probe/r2_random_idm, probe/r2_delta_f, spectrum/rankme, val/rec_loss]
