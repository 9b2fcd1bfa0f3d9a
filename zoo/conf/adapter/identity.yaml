# @package adapter
# No adapter: s = f (needs dims.state == dims.feat). The learning ladder's first rung (docs/learning.md).
name: identity
