# A declared variant of fdm_conditioning (paper App. B.8, Tab. 14): the same pretrain, grid and claims, with each FDM
# also trained on its own free-running rollout (loss/state_rollout.yaml, lambda_rollout 1.0; not in the paper).
# Reported beside the main job, never in its place. About 30 minutes on 2 CPU cores for 3 seeds (2026-12-22: the term
# doubles a trial, 3.4 against 1.7 minutes; the pretrain is the main job's, cached); seeds 3-4 with the pretrain
# trained took 23.6 minutes on a faster day (2026-12-24, BENCHMARKS.md).
name: fdm_conditioning_rollout
description: fdm_conditioning with each FDM also trained on its own rollout (loss=state_rollout; not in the paper).
base:
  preset: act_lam
  scale: cpu
  data: shapes
  # the trials: each FDM learns the frozen states' next step and its own rollout (loss/state_rollout.yaml), on 200 test
  # windows spread over the 80 test episodes (all 1000 add ~1.5 min a trial, ~11 min to the job, for a change in U
  # below a tenth of its seed spread: BENCHMARKS.md, docs/learning.md)
  # lr 1e-3 (the cpu scale's is 3e-4): the job's U spreads, times and cached pretrain were measured at 1e-3 (200 FDM
  # steps, a 450-step pretrain); not yet re-measured at 3e-4
  overrides: ["eval.metrics=[util,rollout]", eval.windows=200, loss=state_rollout, train.steps=200, train.val_every=100,
              train.ckpt_every=100, train.lr=1.0e-3]
pretrain:   # act_lam trained once with the paper's losses
  overrides: ["eval.metrics=[probe,spectrum,attention]", eval.windows=1000, loss=paper, train.steps=450,
              train.val_every=150, train.ckpt_every=150]
  freeze: [adapter, idm, decoder]   # "train only the FDMs" (App. B.8)
grid:
  fdm: [add, concat, xattn, adaln, at]
  seed: [0, 1, 2, 3, 4]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: utilization (paper Tab. 14, App. B.8)
  metrics: [util/U@1, util/U@4, util/U@8, util/U@15]
  paper:
    source: Tab. 14 (App. B.8), the average over SSv2, RT-1, RECON and LoopNav (4 training seeds; ours 5)
    values:
      add:    {util/U@1: 20.4, util/U@4: 24.2, util/U@8: 25.7, util/U@15: 27.5}
      concat: {util/U@1: 20.7, util/U@4: 24.2, util/U@8: 25.5, util/U@15: 25.2}
      xattn:  {util/U@1: 20.2, util/U@4: 23.9, util/U@8: 25.4, util/U@15: 27.1}
      adaln:  {util/U@1: 22.5, util/U@4: 26.4, util/U@8: 27.9, util/U@15: 30.0}
      at:     {util/U@1: 22.8, util/U@4: 30.9, util/U@8: 37.7, util/U@15: 46.3}
  # App. B.8: AT-FDM "achieves the highest average at longer horizons". Not claimed at h = 1 and 4: there Tab. 14
  # has AdaLN above AT on RT-1 (24.6 vs 24.1, 28.9 vs 28.6) and on RECON at h = 1 (32.2 vs 31.1), so the caption
  # of Fig. 6's "consistently" does not hold per dataset at short horizons.
  claims:
    - at > add, concat, xattn, adaln on util/U@8    # average 37.7 against 25.4-27.9, and highest on every dataset
    - at > add, concat, xattn, adaln on util/U@15   # average 46.3 against 25.2-30.0, and highest on every dataset
  note: >-
    The paper pretrains ACT-LAM for 50k steps on real videos and trains ~18M-parameter FDMs on 8000 clips; here the
    pretrain stage has 450 steps and each FDM 200 steps on the built-in shapes world, at the cpu scale's widths.
  deviations:   # chosen for the table as a whole before its verdict (docs/learning.md)
    - what: "each FDM also learns its own free-running rollout (loss=state_rollout, lambda_rollout 1.0)"
      reason: >-
        adopted after the teacher-forced run left AdaLN's U@8 at chance on every seed (-4.5 +- 11.7, still so at
        1000 steps); with it every FDM's U@8 is 20.8-40.8 at 200 steps, at the price of 10-20 points of U@1; the
        term optimises what U measures, so this is a variant, not the protocol (docs/learning.md, 2026-12-22)
    - what: "data and scale: the built-in shapes world at the cpu scale's widths, not SSv2/RT-1/RECON/LoopNav"
      reason: "no GPU and no video datasets in the default setting; compare orderings, not values"
    - what: "pretrain 450 steps (the paper: 50k), FDMs 200 steps at lr 1e-3 on 200 test windows"
      reason: "2 CPU cores; 1000 windows move U by under a tenth of its seed spread (BENCHMARKS.md)"
    - what: "5 training seeds (the paper: 4)"
      reason: >-
        the campaign's rule for a table whose claims need more seeds than fit (issue 42: 5 a row); seeds 3-4 ran as a
        second part at the same tag (results/fdm_conditioning_rollout_s34-faf061c4)
