# @package adapter
name: mlp
scales:
  tiny: {hidden: 16, depth: 1}
  cpu: {hidden: 64, depth: 2}
