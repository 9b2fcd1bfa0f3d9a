# @package encoder
name: patch
scales:
  tiny: {patch_size: 8}
  cpu: {patch_size: 8}
