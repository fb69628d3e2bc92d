# Timestep-level annotations: successful episodes drawn into D_0 with p =
# scale.timestep_probability (the paper's 1/128; scale=cpu: 1/8), each
# with per-step success labels (what sup_demo and sup_and_flat learn from).
defaults:
  - schema
  - _self_

kind: timestep
budget: 1                # 1 | 2 | 4 | 8: multiplies p
probability: ${scale.timestep_probability}  # the scale's (the paper's 1/128; scale=cpu raises it)
reward_fraction: 0.5
validation_fraction: ${scale.validation_fraction}  # V: the scale's share of D, annotated per step, held out of reward training
