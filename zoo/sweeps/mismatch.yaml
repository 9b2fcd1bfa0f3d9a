# Paper Sec. 1, Fig. 1 and App. D.1 (the reconstruction-action mismatch): does a model that reconstructs well also
# learn good actions? Presets x seeds; zoo report correlates the presets' mean val/rec_loss with their mean action
# metrics (zoo.analysis.mismatch: no verdict under 8 presets, so with these 6 it is descriptive).
name: mismatch
description: Reconstruction against action quality across presets and seeds.
base:
  scale: cpu
  # the strongest nuisance level where the minimal LAM and act_lam learn (gaps +0.90, +0.82) and raw Δf still reads
  # the action (0.65): docs/learning.md. On the hard level (data=shapes_nuisance) nothing learns (Δf 0.08)
  data: shapes_nuisance_mild
  # 600 steps, not the cpu scale's 1000: plain_lam (its STT) takes 21 minutes a trial at 600 on one thread, and
  # there every seed of both rows clears its random IDM by 0.3 or more (docs/learning.md, "The mismatch on the mild
  # world"). 300 test windows spread over the test episodes. Fig. 1's caption needs only
  # "grid.preset=[plain_lam,act_lam]": 51 minutes on 2 cores; the whole grid about 2.5 hours.
  overrides: ["eval.metrics=[probe,util,rollout]", eval.windows=300, train.steps=600]
grid:
  # plain_lam (with the STT) is Fig. 1's best reconstructor; plain_lam_no_stt is the same model as baseline.
  preset: [plain_lam, baseline, mformer, baseline_aq, baseline_at, act_lam]
  seed: [0, 1, 2]
report:
  table: reconstruction-action mismatch (paper Fig. 1)
  metrics: [val/rec_loss, val/grid_loss, val/action_loss, probe/mse, util/U@8, rollout/mse@8]
  # Fig. 1's caption: "Although PlainLAM achieves the lowest reconstruction loss, ACT-LAM yields substantially lower
  # grid and action losses and the highest success rate." (success: the planning sweep). Only the first is claimed:
  # each row's grid and action losses are in its own learned state or latent space, so comparing them across models
  # measures the spaces' scales as much as their quality (shown in the table, not judged).
  claims:
    - plain_lam < act_lam on val/rec_loss
  note: >-
    Fig. 1 shows curves, not a table, so there is no paper column; the claims are its caption's ordering, and the
    rank correlations below test the mismatch across every trial. The mild nuisance world adds a distractor sprite,
    background texture and camera jitter that a reconstructor must model and an action need not.
  deviations:
    - what: "the mild nuisance world at the cpu scale, 600 steps (the paper: real video, 50k steps)"
      reason: "the strongest nuisance level where the minimal LAM and act_lam learn (gaps +0.90, +0.82); plain_lam takes 21 minutes a trial at 600 steps (docs/learning.md)"
    - what: "Fig. 1's grid- and action-loss orderings not claimed"
      reason: "each model's losses are in its own state or latent space, so their comparison measures scale as much as quality"
