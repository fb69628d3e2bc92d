# D4PG (distributional DDPG): the paper's supplementary comparison; same nets as CRR.
defaults:
  - schema
  - _self_

name: d4pg
num_qvalue_nets: 1
target_ensemble: min
encoder_update: critic
critic: categorical    # D4PG's C51 critic; scalar gives DDPG
num_atoms: 51
v_min: 0.0
v_max: 25.0
hidden_dims: [256, 256]
lr: 3e-4
clip_norm: null
target_update: soft
tau: 0.005
hard_interval: 100
policy: actor
