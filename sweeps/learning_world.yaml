# The learning ladder's second half (docs/learning.md): the cpu default act_lam (standardised z) on the built-in
# world with its nuisances, one at a time, then all of them with three candidate fixes.
#   zoo sweep learning_world            # 11 rungs x 1 seed, ~30 min on 2 cores
name: learning_world
description: act_lam (cpu scale) on the shapes world, nuisance knobs one at a time, probed on held-out episodes.
base:
  preset: act_lam
  scale: cpu
  data: shapes_nuisance
  overrides: ["eval.metrics=[probe,spectrum]", train.steps=500, train.val_every=250, train.ckpt_every=250]
grid:
  world:
    - {name: clean, data.variant: clean}
    - {name: clean+cov, data.variant: clean, loss.lambda_c: 0.1}
    - &none {name: distractors, data.knobs.distractors: 3, data.knobs.texture: 0.0, data.knobs.color_drift: 0.0,
             data.knobs.flicker: 0.0, data.knobs.jitter: 0.0}
    - {<<: *none, name: texture, data.knobs.distractors: 0, data.knobs.texture: 0.5}
    - {<<: *none, name: color_drift, data.knobs.distractors: 0, data.knobs.color_drift: 0.5}
    - {<<: *none, name: flicker, data.knobs.distractors: 0, data.knobs.flicker: 0.15}
    - {<<: *none, name: jitter, data.knobs.distractors: 0, data.knobs.jitter: 0.02}
    - {name: nuisance}
    - {name: nuisance+rec_frame_l2, loss.rec: frame_l2}
    - {name: nuisance+idm_batch_norm, idm.input_norm: batch}
    - {name: nuisance+cov, loss.lambda_c: 0.1}
  seed: [0]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: act_lam on the nuisance world (docs/learning.md)
  metrics: [probe/r2, probe/r2_random_idm, probe/r2_delta_f, spectrum/rankme, val/rec_loss]
