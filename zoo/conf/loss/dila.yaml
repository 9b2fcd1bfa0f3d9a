# @package loss
# DiLA's code: MSE terms, squared symmetry on moving transitions, exp(-10 std) diversity, weights 0.03.
form: dila
rec: l2
lambda_r: 1.0
lambda_g: 0.03
lambda_a: 0.03
lambda_s: 0.03
lambda_v: 0.03
lambda_c: 0.0      # VICReg covariance on z (not in the paper; docs/learning.md)
lambda_rollout: 0.0   # the FDM's free-running rollout over the window (not in the paper; docs/learning.md)
grid_stopgrad: false
