# Paper App. C Tab. 15: trainable params, GFLOPs per frame (forward + backward), peak memory and throughput at batch 1
# with 16-frame clips. A few training steps only; `zoo bench efficiency` is the side-by-side measurement.
name: efficiency
description: Efficiency of the Tab. 15 rows.
base:
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[eff]", train.steps=10]
grid:
  preset:   # Tab. 15's AQ-IDM only / AT-FDM only are ACT-LAM with one of its modules: Tab. B.1's baseline_aq / _at
    - plain_lam
    - plain_lam_no_stt
    - mformer
    - {name: aq_idm_only, preset: baseline_aq}
    - {name: at_fdm_only, preset: baseline_at}
    - act_lam
max_concurrent: 1
report:
  table: efficiency (paper Tab. 15)
  metrics: [eff/params_trainable, eff/gflops_per_frame, eff/peak_mem_mb, eff/frames_per_s]
