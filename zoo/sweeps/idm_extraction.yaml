# Paper Tab. 2 / Tab. B.1 (linear probing): the same DiLA FDM and decoder with each IDM; lower probe MSE means the
# latent action holds more of the true action.
name: idm_extraction
description: Linear-probe MSE of the DeepConv, M-Former and AQ IDMs with DiLA's FDM.
base:
  preset: baseline
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[probe,spectrum]"]
grid:
  idm: [deepconv, mformer, aq]
  seed: [0, 1]
report:
  table: linear probing (paper Tab. 2)
  metrics: [probe/mse, spectrum/rankme, val/rec_loss]
