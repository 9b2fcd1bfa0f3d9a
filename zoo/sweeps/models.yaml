# Paper Tab. 2 (linear probing MSE, Sec. 4.2): the models compared as wholes, each with its own IDM, FDM and losses:
# MFormer (CoMo's Motion Q-Former IDM, DiLA's FDM), DiLA (our baseline: DiLA's DeepConv IDM and FDM) and ACT-LAM.
# AdaWorld is not a preset here. 9 trials at the cpu scale's 1000 steps, about 2 hours on 2 CPU cores (component_
# ablation's rows take ~12 minutes each); run in parts, `zoo results` assembles them.
name: models
description: Linear-probe MSE of MFormer, DiLA (baseline) and ACT-LAM, each its own model (paper Tab. 2).
base:
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[probe]", eval.probe_data=pusht]
grid:
  preset: [mformer, baseline, act_lam]
  seed: [0, 1, 2]
report:
  table: linear probing of the models (paper Tab. 2)
  metrics: [probe/mse, probe/pusht/mse, val/rec_loss]
  paper:
    source: >-
      Tab. 2, Block Pushing as probe/mse, Push-T as probe/pusht/mse; the baseline row holds DiLA's number (our
      baseline has DiLA's IDM and FDM, not its whole recipe); their ± is over 4 runs per task
    values:
      mformer:  {probe/mse: 0.048, probe/pusht/mse: 0.016}
      baseline: {probe/mse: 0.037, probe/pusht/mse: 0.009}
      act_lam:  {probe/mse: 0.031, probe/pusht/mse: 0.007}
  claims:   # Tab. 2: ACT-LAM best (bold) on both datasets
    - act_lam < baseline, mformer on probe/mse         # 0.031 < 0.037, 0.048
    - act_lam < baseline, mformer on probe/pusht/mse   # 0.007 < 0.009, 0.016
  note: >-
    Each row is its preset's whole recipe (MFormer and the baseline trained the DiLA way, ACT-LAM with the paper's
    losses). Probed on held-out episodes of the shapes world (the paper: Block Pushing) and on Push-T windows no
    model saw in training.
  deviations:
    - what: "1000 steps at lr 3e-4 on the built-in shapes world at the cpu scale (the paper: real video, 50k steps)"
      reason: "2 CPU cores; the recipe under which every Tab. 8 row learns on every seed (docs/learning.md)"
    - what: "M-Former on CoMo's input [s_t, s_{t+1} - s_t] (conf/idm/mformer.yaml's default)"
      reason: "the paper's MFormer is CoMo's Motion Q-Former; on the pair input it cannot fit the action even when trained on it (benchmarks/supervised_idm.py)"
    - what: "Push-T probed on windows no model trained on"
      reason: "at the cpu scale 94% of a Push-T target's variance is the agent's position, and on the step AQ and M-Former stay at chance (docs/learning.md)"
