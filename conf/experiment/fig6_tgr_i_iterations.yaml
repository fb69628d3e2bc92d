# @package _global_
# Paper Fig. 6: TGR-i policies after 0-3 refinement iterations, for reward models with
# several hyperparameters (t0, learning rate), each into a CRR policy; GT as the reference.
# reward_iterations in each result.json also holds V's scores at every iteration.
#   srl-pipeline -m experiment=fig6_tgr_i_iterations
#   srl-pipeline experiment=fig6_tgr_i_iterations pipeline.methods=[gt] task=box   # the GT line
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - override /agent: crr_mc  # the CRR variant that learns on this data (docs/results/training.md)
  - override /reward: tgr_i
  - _self_

data:
  seed: 0
reward:  # thresholded relabelling (ours): CRR-MC's filter needs R = 0 off success
  threshold: 0.5  # [R >= 0.5], not the paper's R (docs/training.md)
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
hydra:
  sweep:
    dir: multirun/pipeline/fig6_tgr_i_iterations
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      reward.iterations: 0,1,2,3
      reward.t0: 50,150,250
      reward.lr: 1e-4,3e-4
      seed: 0
