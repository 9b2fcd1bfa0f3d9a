# Loss-weight search around the paper's App. A.2 weights (lambda_r stays 2.0), by Optuna TPE, on an action metric:
# the validation probe's R² (val/probe_r2, at every validation), not the reconstruction loss, which the paper's point
# (and our mismatch analysis) says does not rank action quality.
name: loss_weights
description: Optuna over lambda_g, lambda_a, lambda_v and lambda_s for act_lam.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[probe]"]
search:
  metric: val/probe_r2
  mode: max
  num_samples: 12
  sampler: tpe
  seed: 0
  space:
    loss.lambda_g: {type: loguniform, low: 0.005, high: 0.5}
    loss.lambda_a: {type: loguniform, low: 0.005, high: 0.5}
    loss.lambda_v: {type: loguniform, low: 0.001, high: 0.1}
    loss.lambda_s: {type: loguniform, low: 0.0001, high: 0.01}
  scheduler: {type: asha, metric: val/probe_r2, mode: max, grace_period: 200, reduction_factor: 2}   # rungs at 200, 400 and 800 of the cpu scale's 1000 steps
report:
  metrics: [val/probe_r2, probe/mse, val/rec_loss]
