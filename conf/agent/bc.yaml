# Behaviour cloning, the paper's baseline: the NLL of the logged actions (run it on D_E via
# train.episodes); with the fixed sigma (model.actor_std) that is an MSE on the actions.
defaults:
  - schema_bc
  - _self_

name: bc
model:
  hidden_dims: [256, 256]
  actor_std: 0.1           # null: tanh-Gaussian with learned sigma | a float: fixed-sigma Gaussian (fraction of the half range)
  hand_frame: true
optim:
  lr: 3e-4
  lr_schedule: cosine      # constant | cosine (decays to 0 over train.steps)
  clip_norm: null
