# @package loss
# The FDM-only objective of the utilization protocol (paper App. B.8, sweeps/fdm_conditioning.yaml): with the
# adapter and IDM frozen, each FDM learns Eq. 2's next state (L_grid) and its own rollout over the window; U(h) is
# measured on those rollouts. The paper names no loss here: teacher forcing alone left AdaLN's U@8 at chance on every
# seed even at 1000 steps; with the rollout term it is 24.0 +- 3.2 at 200 (docs/learning.md, 2026-12-22).
# The decoder is skipped in training (val/rec_loss is still logged through the frozen decoder).
form: paper
rec: l2
lambda_r: 0.0
lambda_g: 1.0
lambda_a: 0.0
lambda_s: 0.0
lambda_v: 0.0
lambda_c: 0.0      # VICReg covariance on z (not in the paper; docs/learning.md)
lambda_rollout: 1.0   # the FDM's free-running rollout over the window (not in the paper)
sigma: 1.0
grid_stopgrad: false
