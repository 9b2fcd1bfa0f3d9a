# @package loss
# Paper Eq. 10-11 with App. A.2 weights.
form: paper
rec: l2           # L_rec (Eq. 10): l2 per patch token | frame_l2 per frame | mse
lambda_r: 2.0
lambda_g: 0.05
lambda_a: 0.05
lambda_s: 0.001
lambda_v: 0.01
lambda_c: 0.0      # VICReg covariance on z (not in the paper; docs/learning.md)
lambda_rollout: 0.0   # the FDM's free-running rollout over the window (not in the paper; docs/learning.md)
sigma: 1.0
grid_stopgrad: false
