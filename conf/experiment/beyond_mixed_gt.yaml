# @package _global_
# CRR with the true reward beside beyond_mixed (issue 20.2): no annotation changes it, so it
# runs once per task and seed, not once per mix.
#   srl-study --figures beyond_mixed                         # runs both experiments
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - override /agent: crr_mc  # the CRR variant that learns on this data, as beyond_mixed
  - _self_

data:
  seed: 0
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
  methods: [gt]
hydra:
  sweep:
    dir: multirun/pipeline/beyond_mixed_gt
  sweeper:
    params:
      task: box,insertion
      seed: 0,1,2
