# @package _global_
# srl-pipeline's built-in default (`make run`): lift, features for the reward and the
# policy, scale=quick, and reward=compare: one job runs GT, BC, TGR-i and
# sup-and-flat. The 300-episode dataset is small: budget 8x gives D_E about 35
# episodes (p = 1/2) and D_0 about 5 (p = 1/16), and V is 5% of D, not 2.5%.
#   srl-pipeline                                   # this
#   srl-pipeline -m reward=gt,sqil,oril,tgr,tgr_i seed=0,1,2   # one method per job instead
defaults:
  - override /task: lift
  - override /obs: features
  - override /scale: quick
  - override /reward: compare
  - override /agent: crr_mc  # our CRR variant, the one that learns on lift in minutes (docs/results/training.md)
  - _self_

supervision:
  budget: 8
  validation_fraction: 0.05
