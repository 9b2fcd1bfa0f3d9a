# The learning ladder's second half (docs/learning.md): the cpu default act_lam (standardised z) on the built-in
# world: the two nuisances that break it alone (docs/learning.md), then all of them with two candidate fixes.
#   zoo sweep learning_world            # 6 rungs x 1 seed, ~20 min on 2 cores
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
    - &none {name: color_drift, data.knobs.distractors: 0, data.knobs.texture: 0.0, data.knobs.color_drift: 0.5,
             data.knobs.flicker: 0.0, data.knobs.jitter: 0.0}
    - {<<: *none, name: flicker, data.knobs.color_drift: 0.0, data.knobs.flicker: 0.15}
    - {name: nuisance}
    - {name: nuisance+rec_frame_l2, loss.rec: frame_l2}
    - {name: nuisance+cov, loss.lambda_c: 0.1}
  seed: [0]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: act_lam on the nuisance world (docs/learning.md)
  metrics: [probe/r2, probe/r2_random_idm, probe/r2_delta_f, spectrum/rankme, val/rec_loss]
