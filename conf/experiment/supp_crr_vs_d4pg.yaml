# @package _global_
# Supplementary: CRR against D4PG, with GT rewards and with a learned reward (TGR-i).
#   srl-pipeline -m experiment=supp_crr_vs_d4pg
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - _self_

data:
  seed: 0
hydra:
  sweep:
    dir: multirun/pipeline/supp_crr_vs_d4pg
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      agent: crr,d4pg
      reward: gt,tgr_i
      seed: 0,1,2
