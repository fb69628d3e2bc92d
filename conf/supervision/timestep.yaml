# Timestep-level annotations: successful episodes drawn into D_0 with p = 1/128, each
# with per-step success labels (what sup_demo and sup_and_flat learn from).
defaults:
  - schema
  - _self_

kind: timestep
budget: 1                # 1 | 2 | 4 | 8: multiplies p
probability: null        # null: the paper's 1/128
reward_fraction: 0.5
validation_fraction: 0.025
