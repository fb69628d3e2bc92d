# Both 64x64 cameras and proprioception, for the reward net and the policy alike.
defaults:
  - schema
  - _self_

env: pixels
reward: pixels
policy: pixels
image_size: 64
