# Episode-level annotations: successful episodes of D drawn into D_E with p =
# scale.episode_probability (the paper's 1/16; scale=cpu: 1/2).
defaults:
  - schema
  - _self_

kind: episode
budget: 1                # 1 | 2 | 4 | 8: multiplies p (the supplementary budget study)
probability: ${scale.episode_probability}  # the scale's (the paper's 1/16; scale=cpu raises it)
reward_fraction: 0.5     # D: the half of D' that reward learning sees
validation_fraction: ${scale.validation_fraction}  # V: the scale's share of D, annotated per step, held out of reward training
