# @package bottleneck
# Per-dimension standardisation of z over the batch (BatchNorm, no affine): z stays visible to the FDM from step 0.
name: norm
