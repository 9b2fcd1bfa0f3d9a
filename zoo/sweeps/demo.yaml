# `zoo demo` (and `make demo`): a sweep that learns in a few minutes on 2 cores, to see what zoo produces.
# The minimal LAM of docs/learning.md (raw features as states, conv FDM with no temporal context, so the latent is
# the only source of the motion; standardised z, the cpu scale's default) with two IDMs, on a small clean built-in
# world with 4-frame windows.
#   zoo sweep demo            # what `zoo demo` runs; `zoo table demo`, `zoo ui` afterwards
name: demo
description: The minimal LAM with an MLP and an AQ IDM, a few hundred steps on the clean shapes world.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  overrides: [adapter=identity, fdm=conv, decoder=identity, 'dims.state=\${dims.feat}',
              dims.frames=4, loss.rec=mse, loss.lambda_r=1.0, loss.lambda_g=0.0, loss.lambda_a=0.0,
              loss.lambda_s=0.0, loss.lambda_v=0.0, train.lr=1.0e-3, train.steps=300, train.val_every=150,
              train.ckpt_every=150, data.episodes=100, data.length=16, "data.windows={train: 1000, val: 100, test: 300}",
              eval.windows=300, "eval.metrics=[probe]"]
grid:
  idm: [mlp, aq]
  seed: [0]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: docs/learning.md's minimal LAM, two IDMs
  metrics: [probe/r2]   # with its references: a random IDM (chance) and a linear readout of raw Δf
