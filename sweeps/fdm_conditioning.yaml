# Paper App. B.8 (utilization table, Tab. B.10): pretrain act_lam, freeze its encoder, adapter, IDM (and decoder),
# then train the five FDMs x seeds on the same frozen states and latents and report
# U(h) = (E_constant - E_action) / E_constant * 100 at h = 1, 4, 8, 15.
# The default (built-in world, cpu scale) finishes on 2 CPU cores in about 15 minutes: `make run`.
name: fdm_conditioning
description: Action utilization of five FDM conditioning mechanisms on a frozen act_lam encoder, adapter and IDM.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[util,rollout]", eval.windows=100, train.steps=100, train.val_every=50,
              train.ckpt_every=50]
pretrain:
  overrides: ["eval.metrics=[probe,spectrum,attention]", train.steps=450, train.val_every=150, train.ckpt_every=150]
  freeze: [adapter, idm, decoder]   # "train only the FDMs" (App. B.8)
grid:
  fdm: [add, concat, xattn, adaln, at]
  seed: [0, 1]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: utilization (paper Tab. B.10)
  metrics: [util/U@1, util/U@4, util/U@8, util/U@15]
