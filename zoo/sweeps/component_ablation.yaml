# Paper Tab. B.1 rows: from PlainLAM to ACT-LAM one component at a time.
name: component_ablation
description: PlainLAM, PlainLAM w/o STT, Baseline, Baseline w/ AQ-IDM, Baseline w/ AT-FDM, ACT-LAM w/o L_var.
base:
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[probe,util,rollout]"]
grid:
  variant:
    - {preset: plain_lam}
    - {preset: plain_lam_no_stt}
    - {preset: baseline}
    - {preset: baseline_aq}
    - {preset: baseline_at}
    - {preset: act_lam, loss.lambda_v: 0.0}
  seed: [0, 1]
report:
  table: component ablation (paper Tab. B.1)
  metrics: [probe/mse, util/U@8, rollout/mse@8, val/rec_loss]
