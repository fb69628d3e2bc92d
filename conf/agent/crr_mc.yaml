# Our CRR variant, the one that learns on this project's data (docs/results/training.md): binary
# weights on the logged return's advantage over the policy's mean Q, a Monte-Carlo C51
# critic, a fixed-sigma actor, cosine lr. Its departures from Wang et al.'s CRR (agent=crr)
# are stated where the code makes them (srl.objectives.crr, .actor_critic, srl.nets.actor).
defaults:
  - schema_crr
  - _self_

name: crr_mc
loss:                      # srl.objectives.CRRConfig
  weight: binary           # f = 1[A > 0] (Wang et al. eq. 3)
  advantage: mean
  advantage_q: return      # departure: A's first term is the logged return-to-go, not Q(s, a) (AWR-style)
  beta: 1.0
  max_weight: 20.0
  num_action_samples: 4
  num_qvalue_nets: 1
  target_ensemble: min
  encoder_update: critic
  return_weight: 1.0       # departure: the critic regresses Monte-Carlo returns (1), not the TD target (0)
model:
  hidden_dims: [256, 256]
  actor_std: 0.1           # departure: fixed-sigma Gaussian (fraction of the half range), not a learned sigma
  hand_frame: true
  critic: categorical      # C51 on v_min..v_max, num_atoms (Q >= v_min)
  num_atoms: 51
  v_min: 0.0
  v_max: 25.0
optim:
  lr: 3e-4
  lr_schedule: cosine      # decays to 0 over train.steps
  clip_norm: null
target_update: soft
tau: 0.005
hard_interval: 100
policy: actor
cwp_samples: 4
