# Paper Sec. 4.4 / Tab. 5 protocol on the environments we have (zoo/planning): train each preset, fit the action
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
  table: visual planning, success % (VP²-style, paper Tab. 5)
  rows: [preset]
  metrics: [planning/success_shapes-reach, planning/success_shapes-push, planning/aggregate_norm]
  paper:
    # aggregate_norm is the mean over tasks of success / the Simulator's success (the definition that gives the
    # paper's 49.04 for ACT-LAM, and 40.65 for DiLA, the grey number beside DiLA's reported 41.44)
    source: >-
      Tab. 5, the aggregate over VP² (RoboSuite and RoboDesk), each task's success over the Simulator's, averaged over
      tasks (4 seeds); the baseline row holds DiLA's number: our baseline has DiLA's IDM and FDM, not its whole recipe
    values:
      act_lam:  {planning/aggregate_norm: 49.04}
      baseline: {planning/aggregate_norm: 40.65}
  claims:   # Sec. 4.4: "ACT-LAM surpasses AdaWorld and DiLA on the majority of tasks"; Tab. 5 aggregate 49.04 > 40.65
    - act_lam > baseline on planning/aggregate_norm
  note: >-
    VP² needs MuJoCo scenes we cannot ship; these are the built-in reach and push tasks with the paper's protocol at
    the cpu scale's budget (10 episodes per task, 32 MPPI samples, short adapter fit and finetune).
  deviations:
    - what: "the built-in reach and push tasks, not VP²'s RoboSuite and RoboDesk scenes"
      reason: "VP² needs MuJoCo scenes we cannot ship"
    - what: "10 episodes a task, 32 MPPI samples, short adapter fit and finetune, cpu scale, 3 seeds (the paper: 4)"
      reason: "2 CPU cores"
