# CRR (Wang et al. 2020), the paper's agent (Sec. 3.4); see docs/objectives.md.
# The defaults are the variant measured to learn on the cpu lift data (docs/training.md):
# binary weights, Monte-Carlo C51 critic, the logged return as A's first term, a fixed-sigma
# actor, cosine lr. The paper's own CRR is
#   agent.advantage_q=critic agent.return_weight=0 agent.weight=exp agent.actor_std=null
#   agent.lr_schedule=constant
defaults:
  - schema
  - _self_

name: crr
weight: binary         # f: exp = min(exp(A/beta), max_weight) | binary = 1[A > 0] | bc = 1
advantage: mean        # baseline over num_action_samples policy samples: mean | max
advantage_q: return    # A's first term: critic = Q(s, a) (the paper's CRR) | return = the logged return-to-go (AWR-style)
beta: 1.0
max_weight: 20.0
num_action_samples: 4
num_qvalue_nets: 1
target_ensemble: min
encoder_update: critic
return_weight: 1.0     # share of the logged return-to-go in the critic's target (0: TD, the paper's; 1: Monte Carlo)
critic: categorical    # scalar (MSE) | categorical (C51, v_min..v_max, num_atoms; Q >= v_min)
num_atoms: 51
v_min: 0.0
v_max: 25.0            # 0/1 rewards, episodes end ~20 steps after success: returns <= ~20
hidden_dims: [256, 256]
actor_std: 0.1        # null: tanh-Gaussian with learned sigma | a float: fixed-sigma Gaussian (fraction of the half range)
hand_frame: true       # features: also the object terms in the hand's frame (srl.nets.encoders.hand_frame_terms)
pixel_precision: fp32   # pixels: the conv trunk's arithmetic, fp32 | bf16 (autocast; ~2x an update on an AMX CPU)
lr: 3e-4
lr_schedule: cosine   # constant | cosine (decays to 0 over train.steps)
clip_norm: null        # global gradient-norm clip (null: none)
target_update: soft    # soft (tau) | hard (copy every hard_interval + 1 updates)
tau: 0.005
hard_interval: 100
policy: actor          # what acts in evaluation: actor (its mode) | cwp
cwp_samples: 4
