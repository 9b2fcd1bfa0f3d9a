# @package loss
# The FDM-only objective of the utilization protocol (paper App. B.8, sweeps/fdm_conditioning.yaml): with the
# adapter and IDM frozen, each FDM learns Eq. 2's next state (L_grid), teacher-forced, as the paper's FDMs are
# trained ("ACT-LAM is trained only in the teacher-forcing paradigm", Sec. 4.1); U(h) is measured on its rollouts.
# The paper names no other loss for this protocol, so this is its default. loss=state_rollout adds the FDM's own
# rollout (not in the paper: sweeps/fdm_conditioning_rollout.yaml, docs/learning.md).
# The decoder is skipped in training (val/rec_loss is still logged through the frozen decoder).
form: paper
rec: l2
lambda_r: 0.0
lambda_g: 1.0
lambda_a: 0.0
lambda_s: 0.0
lambda_v: 0.0
lambda_c: 0.0      # VICReg covariance on z (not in the paper; docs/learning.md)
lambda_rollout: 0.0   # the FDM's free-running rollout over the window (not in the paper; loss=state_rollout)
sigma: 1.0
grid_stopgrad: false
