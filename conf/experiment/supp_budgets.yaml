# @package _global_
# Supplementary: sup-demo and sup-and-flat with 1x, 2x, 4x and 8x the timestep-level
# annotation budget (D_0 drawn with p = b/128; budgets nest: 1x's D_0 is inside 2x's).
#   srl-pipeline -m experiment=supp_budgets
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: timestep
  - override /agent: crr_mc  # the CRR variant that learns on this data (docs/results/training.md)
  - _self_

data:
  seed: 0
reward:  # thresholded relabelling (ours): CRR-MC's filter needs R = 0 off success
  threshold: 0.5  # [R >= 0.5], not the paper's R (docs/training.md)
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
hydra:
  sweep:
    dir: multirun/pipeline/supp_budgets
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      reward: sup_demo,sup_and_flat
      supervision.budget: 1,2,4,8
      seed: 0,1,2
