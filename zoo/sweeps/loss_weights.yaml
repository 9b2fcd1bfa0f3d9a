# Loss-weight search around the paper's App. A.2 weights (lambda_r stays 2.0), by Optuna TPE, on probe MSE.
name: loss_weights
description: Optuna over lambda_g, lambda_a, lambda_v and lambda_s for act_lam.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[probe]"]
search:
  metric: probe/mse
  mode: min
  num_samples: 12
  space:
    loss.lambda_g: {type: loguniform, low: 0.005, high: 0.5}
    loss.lambda_a: {type: loguniform, low: 0.005, high: 0.5}
    loss.lambda_v: {type: loguniform, low: 0.001, high: 0.1}
    loss.lambda_s: {type: loguniform, low: 0.0001, high: 0.01}
  scheduler: {type: asha, metric: val/rec_loss, mode: min, grace_period: 200, reduction_factor: 2}   # rungs at 200 and 400 of 600 steps
report:
  metrics: [probe/mse, val/rec_loss]
