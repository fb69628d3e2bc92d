# Behaviour cloning: the NLL of the logged actions (run it on D_E via train.episodes).
defaults:
  - schema
  - _self_

name: bc
hidden_dims: [256, 256]
lr: 3e-4
clip_norm: null
policy: actor
