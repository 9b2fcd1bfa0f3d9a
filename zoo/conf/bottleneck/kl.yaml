# @package bottleneck
# AdaWorld-style beta-VAE on z; keys: beta (KL weight, 1e-3)
name: kl
