# Paper Tab. 8 (linear probing, App. B.1): the same DiLA FDM and decoder with each IDM; lower probe MSE means the
# latent action holds more of the true action. Tab. 2's model comparison is sweeps/models.yaml.
name: idm_extraction
description: Linear-probe MSE of the DeepConv, M-Former and AQ IDMs with DiLA's FDM.
base:
  preset: baseline
  scale: cpu
  data: shapes
  # also probed on Push-T windows. At the cpu scale that column does not rank IDMs: 94% of an absolute target's
  # variance is the agent's position, and on the step AQ and M-Former stay at chance (benchmarks/probe_actions.py,
  # docs/learning.md)
  overrides: ["eval.metrics=[probe,spectrum]", eval.probe_data=pusht]
grid:
  # M-Former on CoMo's input [s_t | SEP | s_{t+1} - s_t], conf/idm/mformer.yaml's default (docs/learning.md): not a
  # Tab. 8 row, shown for its probe beside the two that are; no claim names it
  idm: [deepconv, mformer, aq]
  seed: [0, 1, 2]
report:
  table: linear probing of the Baseline's IDMs (paper Tab. 8)
  metrics: [probe/mse, probe/pusht/mse, spectrum/rankme, val/rec_loss]
  paper:
    source: >-
      Tab. 8 (Baseline, Baseline w/ AQ-IDM), Block Pushing as probe/mse, Push-T as probe/pusht/mse; their ± is over
      4 probe seeds on one trained model each, not over training seeds like ours
    values:
      deepconv: {probe/mse: 0.061, probe/pusht/mse: 0.018}
      aq:       {probe/mse: 0.035, probe/pusht/mse: 0.011}
  # Sec. 4.2 / Tab. 8: Baseline w/ AQ-IDM below the Baseline. No claim on mformer: Tab. 8 has no M-Former IDM row,
  # and Tab. 2's MFormer is another model (its own FDM and recipe), compared in sweeps/models.yaml
  claims:
    - aq < deepconv on probe/mse         # Tab. 8 Block Pushing 0.035 < 0.061
    - aq < deepconv on probe/pusht/mse   # Tab. 8 Push-T 0.011 < 0.018
  note: >-
    Every IDM shares the baseline's FDM, decoder and losses, so the rows differ in the IDM alone. Probed on held-out
    episodes of the shapes world (the paper: Block Pushing) and on Push-T windows no model saw in training.
  deviations:
    - what: "trained 1000 steps at lr 3e-4 on the built-in shapes world at the cpu scale (the paper: 50k steps on real video)"
      reason: "2 CPU cores; at lr 1e-3 one DeepConv seed per row stayed at chance, at 3e-4 9 of 9 rows learn (docs/learning.md)"
    - what: "probed on held-out shapes episodes for Block Pushing; Push-T probed on windows no model trained on"
      reason: "Block Pushing is not shipped; at the cpu scale 94% of a Push-T target's variance is the agent's position"
