# Paper App. C Tab. 15: trainable params, GFLOPs per frame (forward + backward), peak memory and throughput at batch 1
# with 16-frame clips. A few training steps only; `zoo bench efficiency` is the side-by-side measurement.
name: efficiency
description: Efficiency of the Tab. 15 rows.
base:
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[eff]", train.steps=10]
grid:
  preset:   # Tab. 15's AQ-IDM only / AT-FDM only are ACT-LAM with one of its modules: Tab. 8's baseline_aq / _at
    - plain_lam
    - plain_lam_no_stt
    - mformer
    - {name: aq_idm_only, preset: baseline_aq}
    - {name: at_fdm_only, preset: baseline_at}
    - act_lam
  seed: [0, 1, 2]   # repeated timings: throughput and memory vary run to run
max_concurrent: 1
report:
  table: efficiency (paper Tab. 15)
  metrics: [eff/params_trainable, eff/gflops_per_frame, eff/peak_mem_mb, eff/frames_per_s]
  paper:
    source: Tab. 15 (App. C), paper scale on one A6000, one measurement a row (its params and GiB written as counts and MB)
    values:
      plain_lam:        {eff/params_trainable: 118400000.0, eff/peak_mem_mb: 9626.0, eff/gflops_per_frame: 162.4, eff/frames_per_s: 45.8}
      plain_lam_no_stt: {eff/params_trainable: 67300000.0, eff/peak_mem_mb: 5837.0, eff/gflops_per_frame: 70.1, eff/frames_per_s: 79.6}
      mformer:          {eff/params_trainable: 39900000.0, eff/peak_mem_mb: 5734.0, eff/gflops_per_frame: 109.3, eff/frames_per_s: 68.9}
      aq_idm_only:      {eff/params_trainable: 44700000.0, eff/peak_mem_mb: 4096.0, eff/gflops_per_frame: 64.3, eff/frames_per_s: 118.1}
      at_fdm_only:      {eff/params_trainable: 78700000.0, eff/peak_mem_mb: 3379.0, eff/gflops_per_frame: 50.6, eff/frames_per_s: 155.9}
      act_lam:          {eff/params_trainable: 54600000.0, eff/peak_mem_mb: 3789.0, eff/gflops_per_frame: 68.2, eff/frames_per_s: 124.7}
  claims:   # App. C and Tab. 15: ACT-LAM is lighter and faster than the PlainLAM family and MFormer
    - act_lam < plain_lam, plain_lam_no_stt, mformer on eff/gflops_per_frame   # 68.2 < 162.4, 70.1, 109.3
    - act_lam > plain_lam, plain_lam_no_stt, mformer on eff/frames_per_s       # 124.7 > 45.8, 79.6, 68.9
    - act_lam < plain_lam, plain_lam_no_stt, mformer on eff/peak_mem_mb        # 3.7 < 9.4, 5.7, 5.6 GiB
  note: >-
    The cpu scale's widths, one CPU thread, not the paper's GPU: ratios between rows carry over at best roughly,
    since FLOPs per frame scale with the widths and a CPU has no GPU's parallelism. `zoo bench efficiency --scale
    paper` measures the paper's sizes.
  deviations:
    - what: "the cpu scale's widths on one CPU thread (the paper: paper scale on one A6000)"
      reason: "no GPU in the default setting; `zoo bench efficiency --scale paper` measures the paper's sizes"
