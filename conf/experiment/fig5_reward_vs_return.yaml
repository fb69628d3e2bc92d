# @package _global_
# Paper Fig. 5: reward-model quality on V (precision, F-score, AUC-PR) against the final
# policy return, with Pearson r, on box and insertion: several reward models per method
# (learning rates, seeds), each trained into a CRR policy. sup_demo and sup_and_flat run
# on timestep-level annotations (the pipeline switches supervision for them).
#   srl-pipeline -m experiment=fig5_reward_vs_return
# srl-report's scatter figure reads reward_quality and final from every result.json.
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - override /agent: crr_mc  # the CRR variant that learns on this data (docs/results/training.md)
  - override /reward: oril
  - _self_

data:
  seed: 0
reward:  # thresholded relabelling (ours): CRR-MC's filter needs R = 0 off success
  threshold: 0.5  # [R >= 0.5], not the paper's R (docs/training.md)
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
hydra:
  sweep:
    dir: multirun/pipeline/fig5_reward_vs_return
  sweeper:
    params:
      task: box,insertion
      reward: oril,tgr_i,sup_demo,sup_and_flat
      reward.lr: 1e-4,3e-4,1e-3
      seed: 0,1
