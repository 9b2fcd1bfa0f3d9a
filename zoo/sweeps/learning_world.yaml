# The learning ladder's second half (docs/learning.md): the cpu default act_lam (standardised z) on the built-in
# world with every nuisance on, and two candidate fixes (single knobs: docs/learning.md).
#   zoo sweep learning_world            # 11 rungs x 1 seed, ~35 min on 2 cores
#   zoo sweep learning_world "grid.world=[minimal@mild,minimal@medium,minimal@strong,minimal@hard]"   # the levels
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
    # the nuisance levels, mild to hard (issue 24): the minimal LAM (which must learn wherever the action is visible
    # in the features) and act_lam at each; the mismatch sweep runs at the strongest level both learn
    - &minimal {name: minimal@mild, data: shapes_nuisance_mild, adapter: identity, idm: mlp, fdm: conv,
                decoder: identity, bottleneck: none, dims.state: '\${dims.feat}', loss.rec: mse, loss.lambda_r: 1.0,
                loss.lambda_g: 0.0, loss.lambda_a: 0.0, loss.lambda_s: 0.0, loss.lambda_v: 0.0}
    - {<<: *minimal, name: minimal@medium, data: shapes_nuisance_medium}
    - {<<: *minimal, name: minimal@strong, data: shapes_nuisance_strong}
    - {<<: *minimal, name: minimal@hard, data: shapes_nuisance}
    - {name: act_lam@mild, data: shapes_nuisance_mild}
    - {name: act_lam@medium, data: shapes_nuisance_medium}
    - {name: act_lam@strong, data: shapes_nuisance_strong}
  seed: [0]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: act_lam on the nuisance world (docs/learning.md)
  metrics: [probe/r2, probe/r2_random_idm, probe/r2_delta_f, spectrum/rankme, val/rec_loss]
