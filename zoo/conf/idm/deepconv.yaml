# @package idm
name: deepconv
scales:        # per-scale sizes; the dataclass defaults are the paper scale (DiLA's widths, ~36M)
  tiny: {channels: 8, max_channels: 16, blocks: [1], head_hidden: 32}
  cpu: {channels: 32, max_channels: 128, blocks: [1, 1, 1], head_hidden: 256}
