# Paper Tab. 2 / Tab. 8 (linear probing, App. B.1): the same DiLA FDM and decoder with each IDM; lower probe MSE means the
# latent action holds more of the true action.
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
  # M-Former on CoMo's input [s_t | SEP | s_{t+1} - s_t], the Motion Q-Former the paper's MFormer takes from CoMo:
  # on the pair input (Moto's layout, the component's default) it cannot fit the action even when trained on it,
  # and its row sat at chance (docs/learning.md)
  idm: [deepconv, {name: mformer, idm: mformer, idm.input: difference}, aq]
  seed: [0, 1, 2]
report:
  table: linear probing (paper Tab. 2 and Tab. 8)
  metrics: [probe/mse, probe/pusht/mse, spectrum/rankme, val/rec_loss]
  paper:
    source: >-
      Tab. 8 (Baseline, Baseline w/ AQ-IDM) and Tab. 2 (MFormer), Block Pushing as probe/mse, Push-T as
      probe/pusht/mse; their ± is over 4 probe seeds on one trained model each, not over training seeds like ours
    values:
      deepconv: {probe/mse: 0.061, probe/pusht/mse: 0.018}
      mformer:  {probe/mse: 0.048, probe/pusht/mse: 0.016}
      aq:       {probe/mse: 0.035, probe/pusht/mse: 0.011}
  claims:   # Sec. 4.2: AQ-IDM "extracts more informative and action-relevant transition cues"
    - aq < deepconv, mformer on probe/mse         # Tab. 8 Block Pushing 0.035 < 0.061; Tab. 2 MFormer 0.048
    - aq < deepconv, mformer on probe/pusht/mse   # Tab. 8 Push-T 0.011 < 0.018; Tab. 2 MFormer 0.016
  note: >-
    The paper's MFormer row is the MFormer model (its own recipe), not an M-Former IDM in the baseline; here every
    IDM shares the baseline's FDM, decoder and losses, so the rows differ in the IDM alone. Probed on held-out
    episodes of the shapes world (the paper: Block Pushing) and on Push-T windows no model saw in training.
