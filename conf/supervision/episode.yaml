# Episode-level annotations: successful episodes of D drawn into D_E with p = 1/16.
defaults:
  - schema
  - _self_

kind: episode
budget: 1                # 1 | 2 | 4 | 8: multiplies p (the supplementary budget study)
probability: null        # null: the paper's 1/16
reward_fraction: 0.5     # D: the half of D' that reward learning sees
validation_fraction: 0.025  # V: annotated per step, held out of reward training
