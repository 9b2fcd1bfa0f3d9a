# Paper Fig. 1 / Sec. 4.5: does a model that reconstructs well also learn good actions? Presets x seeds; zoo report
# computes the rank correlation between val/rec_loss and each action metric across these trials.
name: mismatch
description: Reconstruction against action quality across presets and seeds.
base:
  scale: cpu
  data: shapes_nuisance
  overrides: ["eval.metrics=[probe,util,rollout]"]
grid:
  # plain_lam (with the STT) is Fig. 1's best reconstructor; plain_lam_no_stt is the same model as baseline.
  preset: [plain_lam, baseline, mformer, baseline_aq, baseline_at, act_lam]
  seed: [0, 1]
report:
  table: reconstruction-action mismatch (paper Fig. 1)
  metrics: [val/rec_loss, probe/mse, util/U@8, rollout/mse@8]
