# Proprioception and object state; nothing is rendered.
defaults:
  - schema
  - _self_

env: features
reward: features
policy: features
image_size: 64
