# Episode and timestep annotations together (ours): the episode level's annotation cost
# (budget * scale.episode_probability per successful episode), a share of it spent on
# per-step labels (D_0), each such episode costing timestep_cost episode labels. Every
# annotated episode is in D_E; reward=tgr_and_sup reads both kinds of label.
defaults:
  - schema
  - _self_

kind: mixed
budget: 1                # 1 | 2 | 4 | 8: multiplies p
probability: ${scale.episode_probability}  # the cost's rate: the episode level's p
timestep_share: 0.5      # the share of the cost spent on timestep labels (0: episode level, 1: timestep level)
timestep_cost: 8         # k: one timestep-annotated episode in episode labels (the paper's 1/16 against 1/128)
reward_fraction: 0.5
validation_fraction: ${scale.validation_fraction}  # V: the scale's share of D, annotated per step, held out of reward training
