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
  schedule: constant   # the paper's; cosine decays lr to 0 over train.steps (a run then resumes only at the same steps)
  val_every: 200
  val_windows: 256     # validation batches come from this many fixed val windows
  ckpt_every: 200
  bf16: false          # autocast on CUDA
  compile: false       # torch.compile the LAM for training (first steps compile)
  threads: 0           # torch intra-op threads; 0 = the cores divided among the trainers running (zoo/cores.py)
  run_dir: null        # checkpoints; null = .cache/runs/<config hash> under the project root
  init_from: null      # a checkpoint (or run dir) to initialise parts from
  init_parts: []       # e.g. [adapter, idm]
  freeze: []           # parts kept fixed, e.g. [adapter, idm] (the encoder is always frozen)

eval:
  metrics: [probe, util, rollout, spectrum, eff, attention, umap, ssim]   # metric families: `zoo list metrics`
  windows: 200         # held-out test windows used by the metrics
  probe_data: null     # also probe on another data group's held-out windows, e.g. pusht -> probe/pusht/mse
  # each family's own config (zoo/metrics/<family>.py)
  probe: {seeds: [0, 1, 2, 3], method: closed_form, epochs: 5000}   # method: closed_form | sgd (the paper's)
  util: {horizons: [1, 4, 8, 15]}
  rollout: {horizons: [1, 4, 8, 15]}
  ssim: {horizons: [1, 4, 8, 15]}
  spectrum: {step: -1}   # which transition of each window gives its latent
  eff: {warmup: 2, steps: 5, batch_size: 1}
  attention: {mode: both}
  umap: {max_points: 5000}
  planning:            # the `planning` family and `zoo plan` (zoo/planning): paper App. B.9 numbers; scales shrink them
    tasks: [shapes-reach, shapes-push]   # also: pusht
    episodes: 100
    steps: 15
    episode_seed: 1000
    cost: feature      # feature | state | pixel (pixel decoders only)
    pyramid: true
    adapter: {hidden: 256, trajectories: 100, epochs: 3000, lr: 0.01, batch_size: 10}
    finetune: {steps: 3000, lr: 1.0e-4, weight_decay: 1.0e-5, batch_size: 8, grad_clip: 1.0}
    mppi: {context: 2, horizon: 10, samples: 200, temperature: 0.05, iterations: 1, noise_std: 0.5, noise_beta: 0.5,
           warm_start: true, replan_every: 1}

tracking:
  uri: null            # null = sqlite:///<project>/mlruns/mlflow.db; or any MLflow URI, e.g. http://host:5000
  experiment: lam-zoo
  system_metrics: 10   # seconds between CPU/memory/GPU samples (the MLflow UI's System metrics tab); 0: off
