# A confirmatory run of Fig. 1's caption claim (paper Sec. 1, Fig. 1), judged on its own: `mismatch` left
# plain_lam < act_lam on val/rec_loss inconclusive at 3 seeds a row (g 1.82, p 0.043, Holm p 0.085) and said it needs
# about 6 seeds a row. Adding seeds to that run after seeing p = 0.043 would be optional stopping, so this file runs 6
# new seeds (3-8) of the two rows at mismatch's recipe, declared before it ran (the closing note of 2026-12-24), and
# is never pooled with mismatch's seeds 0-2. About 85 minutes on 2 CPU cores (12 trials at 600 steps, two at once).
name: mismatch_confirm
description: Fig. 1's plain_lam < act_lam on reconstruction, on 6 new seeds a row, judged apart from mismatch.
base:
  scale: cpu
  data: shapes_nuisance_mild   # mismatch's world, steps and test windows (its comments say why)
  overrides: ["eval.metrics=[probe,util,rollout]", eval.windows=300, train.steps=600]
grid:
  preset: [plain_lam, act_lam]
  seed: [3, 4, 5, 6, 7, 8]
report:
  table: reconstruction-action mismatch, Fig. 1's two rows (confirmatory)
  metrics: [val/rec_loss, val/grid_loss, val/action_loss, probe/mse, util/U@8, rollout/mse@8]
  claims:
    - plain_lam < act_lam on val/rec_loss   # Fig. 1: "PlainLAM achieves the lowest reconstruction loss"
  note: >-
    Fig. 1 shows curves, not a table, so there is no paper column. The claim is its caption's first ordering, tested
    once on seeds that the exploratory run (mismatch, seeds 0-2) did not use.
  deviations:
    - what: "the mild nuisance world at the cpu scale, 600 steps (the paper: real video, 50k steps)"
      reason: "mismatch's recipe, unchanged, so that this run tests that run's claim"
    - what: "seeds 3-8, 6 a row, judged without mismatch's seeds 0-2"
      reason: "the number the exploratory run's power analysis named, fixed before this run; pooling would be optional stopping"
