# @package loss
# loss=state plus the FDM's own free-running rollout over the window (lambda_rollout 1.0; not in the paper). U(h)
# scores rollouts and teacher forcing shows the FDM only true states: with the term every FDM's U@8 leaves chance at
# 200 steps (AdaLN -4.5 +- 11.7 -> 24.0 +- 3.2), at the price of 10-20 points of U@1 (docs/learning.md, "The FDM
# objective"). A declared variant of the utilization protocol: sweeps/fdm_conditioning_rollout.yaml.
form: paper
rec: l2
lambda_r: 0.0
lambda_g: 1.0
lambda_a: 0.0
lambda_s: 0.0
lambda_v: 0.0
lambda_c: 0.0
lambda_rollout: 1.0
sigma: 1.0
grid_stopgrad: false
