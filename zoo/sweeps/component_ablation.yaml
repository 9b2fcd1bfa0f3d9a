# Paper Tab. 8 (App. B.1) rows: from PlainLAM to ACT-LAM one component at a time.
name: component_ablation
description: PlainLAM, PlainLAM w/o STT, Baseline, Baseline w/ AQ-IDM, Baseline w/ AT-FDM, ACT-LAM w/o L_var.
base:
  scale: cpu
  data: shapes
  # Tab. 8 is a probe table. The cpu scale's recipe, 1000 steps at lr 3e-4: every row learns on every seed (18 of
  # 18, run in parts: R² 0.51-0.98, each 0.47+ above its random IDM's), where at lr 1e-3 one seed per DeepConv row
  # stayed at chance (docs/learning.md). About 3.5 hours for the 18 trials on 2 cores; run in parts, `zoo results`
  # assembles them (2026-12-22: all 18 in one store, the four claims inconclusive on 3 seeds a row)
  overrides: ["eval.metrics=[probe]"]
grid:
  variant:
    - {name: plain_lam, preset: plain_lam}
    - {name: plain_lam_no_stt, preset: plain_lam_no_stt}
    - {name: baseline, preset: baseline}
    - {name: baseline_aq, preset: baseline_aq}
    - {name: baseline_at, preset: baseline_at}
    - {name: act_lam_no_var, preset: act_lam, loss.lambda_v: 0.0}
  seed: [0, 1, 2]
report:
  table: component ablation (paper Tab. 8, App. B.1)
  metrics: [probe/mse, val/rec_loss]
  paper:
    source: >-
      Tab. 8 (App. B.1), Block Pushing; its ± is over 4 probe seeds on one trained model each, not over training
      seeds like ours
    values:
      plain_lam:        {probe/mse: 0.103}
      plain_lam_no_stt: {probe/mse: 0.104}
      baseline:         {probe/mse: 0.061}
      baseline_aq:      {probe/mse: 0.035}
      baseline_at:      {probe/mse: 0.050}
      act_lam_no_var:   {probe/mse: 0.033}
  claims:   # the orderings of Tab. 8's Block Pushing column (the paper states no sentence about them beyond the table)
    - baseline < plain_lam_no_stt on probe/mse              # Baseline 0.061 < PlainLAM w/o STT 0.104
    - baseline_aq < baseline on probe/mse                   # Baseline w/ AQ-IDM 0.035 < Baseline 0.061
    - baseline_at < baseline on probe/mse                   # Baseline w/ AT-FDM 0.050 < Baseline 0.061
    - act_lam_no_var < baseline_aq, baseline_at on probe/mse  # ACT-LAM w/o L_var 0.033 < 0.035, 0.050 (bold)
  note: >-
    The paper trains each row 50k steps on real video and probes on Block Pushing; here each row trains the cpu
    scale's widths for 1000 steps on the built-in shapes world and is probed on its held-out episodes.
  deviations:
    - what: "1000 steps at lr 3e-4 on the built-in shapes world at the cpu scale (the paper: 50k steps on real video)"
      reason: "2 CPU cores; at lr 1e-3 one seed per DeepConv row stayed at chance, at 3e-4 18 of 18 trials learn (docs/learning.md)"
    - what: "z standardised (bottleneck norm) and frame_l2 reconstruction, the cpu scale's defaults"
      reason: "AQ-IDM's z collapses without norm in this budget; per-token L2 holds the DeepConv rows at chance (docs/learning.md)"
