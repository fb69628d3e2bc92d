# @package _global_
# The GT reference of experiment=beyond_active (issue 20.5): GT reads the true reward, not the
# annotations, so it runs once per task and seed, at the episode level (no ensemble to train).
#   srl-pipeline -m experiment=beyond_active_gt
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - override /agent: crr_mc  # the CRR variant that learns on this data, as beyond_active
  - _self_

data:
  seed: 0
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
hydra:
  sweep:
    dir: multirun/pipeline/beyond_active_gt
  sweeper:
    params:
      task: box,insertion
      pipeline.methods: "[gt]"
      seed: 0,1,2
