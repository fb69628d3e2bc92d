# @package _global_
# Supplementary: CRR against D4PG, with GT rewards and with a learned reward (TGR-i).
#   srl-pipeline -m experiment=supp_crr_vs_d4pg
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - override /agent: crr_mc  # without -m; the sweep runs crr_mc and d4pg
  - _self_

data:
  seed: 0
reward:  # thresholded relabelling (ours): CRR-MC's filter needs R = 0 off success
  threshold: 0.5  # [R >= 0.5], not the paper's R (docs/training.md)
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
hydra:
  sweep:
    dir: multirun/pipeline/supp_crr_vs_d4pg
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      agent: crr_mc,d4pg  # crr_mc: the CRR that learns on this data; add crr for Wang et al.'s
      reward: gt,tgr_i
      seed: 0,1,2
