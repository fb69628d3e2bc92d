# D4PG (distributional DDPG): the paper's supplementary comparison; same nets as CRR.
defaults:
  - schema
  - _self_

name: d4pg
num_qvalue_nets: 1
target_ensemble: min
encoder_update: critic
return_weight: 0.0      # share of the logged return-to-go in the critic's target (0: TD, 1: Monte Carlo)
critic: categorical    # D4PG's C51 critic; scalar gives DDPG
num_atoms: 51
v_min: 0.0
v_max: 25.0
hidden_dims: [256, 256]
actor_std: null       # null: tanh-Gaussian with learned sigma | a float: fixed-sigma Gaussian (fraction of the half range)
hand_frame: true       # features: also the object terms in the hand's frame (srl.nets.encoders.hand_frame_terms)
pixel_precision: fp32   # pixels: the conv trunk's arithmetic, fp32 | bf16 (autocast; ~2x an update on an AMX CPU)
lr: 3e-4
lr_schedule: constant  # constant | cosine (decays to 0 over train.steps)
clip_norm: null        # global gradient-norm clip (null: none)
target_update: soft
tau: 0.005
hard_interval: 100
policy: actor
