# CRR as Wang et al. (2020) define it, the paper's agent (Sec. 3.4): a TD critic,
# A = Q(s, a) - mean_j Q(s, a_j) over 4 policy samples, exp weights (beta 1, clip 20), a
# tanh-Gaussian actor with learned sigma, constant lr. It has not learned on this project's
# CPU data (docs/results/training.md), so the study presets use crr_mc.
defaults:
  - schema_crr
  - _self_

name: crr
loss:                      # srl.objectives.CRRConfig
  weight: exp              # f: exp = min(exp(A/beta), max_weight) (Wang et al. eq. 4) | binary = 1[A > 0] (eq. 3) | bc = 1
  advantage: mean          # A's baseline over num_action_samples policy samples: mean (CRR's main) | max
  advantage_q: critic      # A's first term: critic = Q(s, a) (CRR's) | return = the logged return-to-go
  beta: 1.0
  max_weight: 20.0
  num_action_samples: 4
  num_qvalue_nets: 1
  target_ensemble: min
  encoder_update: critic
  return_weight: 0.0       # share of the logged return-to-go in the critic's target: 0 = TD (CRR's eq. 1)
model:
  hidden_dims: [256, 256]
  actor_std: null          # tanh-Gaussian with learned sigma (CRR's)
  hand_frame: true         # features: also the object terms in the hand's frame
  # Categorical (C51): Wang et al. train a distributional critic (eq. 1 with a
  # cross-entropy, as in D4PG), and so does Acme's CRR, which the paper ran.
  critic: categorical
  num_atoms: 51
  v_min: 0.0
  v_max: 25.0              # 0/1 rewards, episodes end ~20 steps after success: returns <= ~20
optim:
  lr: 1e-4                 # the paper's (Konyushkova et al. Sec. 4, at batch 1024)
  lr_schedule: constant
  clip_norm: null          # global gradient-norm clip (null: none)
target_update: hard        # Acme's CRR: a hard copy of the targets every 100 updates
tau: 0.005
hard_interval: 99          # copy every hard_interval + 1 = 100 updates
policy: actor              # what acts in evaluation: actor (its mode) | cwp
cwp_samples: 4
