# The env emits cameras and features; the reward net reads pixels, the policy features
# (the `cpu` scale's split: pixel policies need a GPU).
defaults:
  - schema
  - _self_

env: both
reward: pixels
policy: features
image_size: 64
