# Paper App. B.8 (utilization, Tab. 14): pretrain act_lam, freeze its encoder, adapter, IDM (and decoder),
# then train the five FDMs x seeds on the same frozen states and latents and report
# U(h) = (E_constant - E_action) / E_constant * 100 at h = 1, 4, 8, 15. Each FDM is trained on the paper's own
# objective for its FDMs, the teacher-forced next state (loss/state.yaml; the paper names no other for this
# protocol). The rollout-trained FDMs are a declared variant beside it: sweeps/fdm_conditioning_rollout.yaml.
# The default (built-in world, cpu scale, 3 seeds) took 17.7 minutes on a fresh clone on 2 CPU cores (2026-12-24;
# its pretrain 4.5 of them, cached for the next run; 42.5 on a day the VM ran 2.5x slower: BENCHMARKS.md): `make run`.
name: fdm_conditioning
description: Action utilization of five FDM conditioning mechanisms on a frozen act_lam encoder, adapter and IDM.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  # the trials: each FDM learns the frozen states' next step, teacher-forced (loss/state.yaml), scored on 200 test
  # windows spread over the 80 test episodes (all 1000 add ~1.5 min a trial, ~11 min to the job, for a change in U
  # below a tenth of its seed spread: BENCHMARKS.md, docs/learning.md)
  # lr 1e-3 (the cpu scale's is 3e-4): the job's U spreads, times and cached pretrain were measured at 1e-3 (200 FDM
  # steps, a 450-step pretrain); not yet re-measured at 3e-4
  overrides: ["eval.metrics=[util,rollout]", eval.windows=200, loss=state, train.steps=200, train.val_every=100,
              train.ckpt_every=100, train.lr=1.0e-3]
pretrain:   # act_lam trained once with the paper's losses
  overrides: ["eval.metrics=[probe,spectrum,attention]", eval.windows=1000, loss=paper, train.steps=450,
              train.val_every=150, train.ckpt_every=150]
  freeze: [adapter, idm, decoder]   # "train only the FDMs" (App. B.8)
grid:
  fdm: [add, concat, xattn, adaln, at]
  seed: [0, 1, 2]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: utilization (paper Tab. 14, App. B.8)
  metrics: [util/U@1, util/U@4, util/U@8, util/U@15]
  paper:
    source: Tab. 14 (App. B.8), the average over SSv2, RT-1, RECON and LoopNav (4 training seeds; ours 3)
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
    - what: "data and scale: the built-in shapes world at the cpu scale's widths, not SSv2/RT-1/RECON/LoopNav"
      reason: "no GPU and no video datasets in the default setting; compare orderings, not values"
    - what: "pretrain 450 steps (the paper: 50k), FDMs 200 steps at lr 1e-3 on 200 test windows"
      reason: "2 CPU cores; 1000 windows move U by under a tenth of its seed spread (BENCHMARKS.md)"
    - what: "3 training seeds (the paper: 4)"
      reason: "time: each seed is 5 FDM trials"
