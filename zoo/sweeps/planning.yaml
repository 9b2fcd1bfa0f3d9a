# Paper Sec. 4.4 / Tab. 4 protocol on the environments we have (zoo/planning): train each preset, fit the action
# adapter, finetune adapter + FDM, plan with MPPI; success % per task and the aggregate normalised by the same MPPI
# on the true simulator (cached, model-independent). Add pusht with
#   zoo sweep planning "base.overrides=[eval.metrics=[planning],eval.planning.tasks=[shapes-reach,shapes-push,pusht]]"
name: planning
description: Visual planning success (VP²-style) of act_lam against the baseline on the built-in reach and push tasks.
base:
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[planning]"]
grid:                   # seed first: both presets of seed 0 run first
  seed: [0, 1, 2]
  preset: [act_lam, baseline]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: visual planning, success % (VP²-style, paper Tab. 4)
  rows: [preset]
  metrics: [planning/success_shapes-reach, planning/success_shapes-push, planning/aggregate_norm]
  paper:
    source: Tab. 4, the aggregate over VP² (RoboSuite and RoboDesk), normalised by the Simulator (4 seeds)
    values:
      act_lam:  {planning/aggregate_norm: 49.04}
      baseline: {planning/aggregate_norm: 41.44}   # the paper's DiLA row: baseline is DiLA's IDM and FDM
  claims:
    - act_lam > baseline on planning/aggregate_norm
  note: >-
    VP² needs MuJoCo scenes we cannot ship; these are the built-in reach and push tasks with the paper's protocol at
    the cpu scale's budget (10 episodes per task, 32 MPPI samples, short adapter fit and finetune).
