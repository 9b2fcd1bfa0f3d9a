# @package bottleneck
# LAPO/Genie-style VQ on z; keys: codes (codebook size, 64), beta (commitment weight, 0.25)
name: vq
