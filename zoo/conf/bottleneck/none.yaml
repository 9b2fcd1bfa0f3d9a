# @package bottleneck
name: none
