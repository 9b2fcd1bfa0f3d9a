# @package decoder
# No decoder: f_hat = s_hat (needs dims.state == dims.feat). The learning ladder's first rung (docs/learning.md).
name: identity
