# Paper App. B.8 (utilization table, Tab. B.10): pretrain act_lam, freeze its encoder, adapter and IDM, then train
# the five FDMs x seeds on the same frozen states and report U(h) = (E_const - E_action) / E_const * 100.
# The default (built-in world, cpu scale) finishes on 2 CPU cores in about 15 minutes.
name: fdm_conditioning
description: Action utilization of five FDM conditioning mechanisms on a frozen act_lam encoder, adapter and IDM.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[util,rollout]"]
pretrain:
  overrides: ["eval.metrics=[probe]"]
  freeze: [adapter, idm, decoder]   # "train only the FDMs" (App. B.8)
grid:
  fdm: [add, concat, xattn, adaln, at]
  seed: [0, 1]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: utilization (paper Tab. B.10)
  metrics: [util/U@1, util/U@4, util/U@8, util/U@15]
