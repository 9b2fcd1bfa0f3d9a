# Root config. Groups pick components by registry name; `preset` picks a paper row, `scale` the sizes.
# Override anything from the CLI: `zoo train preset=baseline idm=aq fdm.depth=2 loss.lambda_v=0`.
defaults:
  - encoder: patch
  - processor: none
  - adapter: mlp
  - idm: aq
  - bottleneck: none
  - fdm: at
  - decoder: initial_frame_fusion
  - data: shapes
  - loss: paper
  - _self_
  - preset: act_lam
  - scale: cpu

seed: 0
device: auto   # auto | cpu | cuda
dims: {feat: 768, state: 128, latent: 256, grid: 16, frames: 16}   # set by the scale

train:
  steps: 2000
  batch_size: 16
  lr: 1.0e-4
  betas: [0.9, 0.999]
  weight_decay: 1.0e-5
  grad_clip: 1.0
  val_every: 200
  val_windows: 256     # validation batches come from this many fixed val windows
  ckpt_every: 200
  bf16: false          # autocast on CUDA
  threads: 0           # torch intra-op threads; 0 = torch's default
  run_dir: null        # checkpoints; null = .cache/runs/<config hash> under the project root
  init_from: null      # a checkpoint (or run dir) to initialise parts from
  init_parts: []       # e.g. [adapter, idm]
  freeze: []           # parts kept fixed, e.g. [adapter, idm] (the encoder is always frozen)

eval:
  metrics: [probe, util, rollout, spectrum, eff, attention, umap, ssim]
  windows: 200         # held-out test windows used by the metrics
  probe_data: null     # also probe on another data group's held-out windows, e.g. pusht -> probe/pusht/mse

tracking:
  uri: null            # null = sqlite:///<project>/mlruns/mlflow.db; or any MLflow URI, e.g. http://host:5000
  experiment: lam-zoo
