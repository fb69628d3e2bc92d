# D4PG (distributional DDPG), the paper's supplementary comparison: a deterministic policy
# gradient through a C51 TD critic, on the same nets as CRR.
defaults:
  - schema_d4pg
  - _self_

name: d4pg
loss:                      # srl.objectives.D4PGConfig
  num_qvalue_nets: 1
  target_ensemble: min
  encoder_update: critic
  return_weight: 0.0       # share of the logged return-to-go in the critic's target (0: TD, 1: Monte Carlo)
model:
  hidden_dims: [256, 256]
  actor_std: null
  hand_frame: true
  critic: categorical      # D4PG's C51 critic; scalar gives DDPG
  num_atoms: 51
  v_min: 0.0
  v_max: 25.0
optim:
  lr: 3e-4
  lr_schedule: constant
  clip_norm: null
target_update: soft
tau: 0.005
hard_interval: 100
