# @package _global_
# Beyond the paper (issue 20.2): episode and timestep labels together at equal annotation
# cost (supervision=mixed, reward=tgr_and_sup, ours). timestep_share f of the episode
# level's cost goes to per-step labels, each timestep-annotated episode costing
# timestep_cost k episode labels: f = 0 is TGR on the episode level's D_E, f = 1 (k = 8)
# sup-and-flat on the timestep level's D_0. BC beside it (it clones every annotated episode);
# GT, which no annotation changes, once per task and seed: experiment beyond_mixed_gt.
#   srl-pipeline -m experiment=beyond_mixed                  # the paper's scale (GPU)
#   srl-study --figures beyond_mixed                         # here: scale=cpu obs=both, with records
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: mixed
  - override /reward: tgr_and_sup
  - override /agent: crr_mc  # the CRR variant that learns on this data (docs/results/training.md)
  - _self_

data:
  seed: 0
reward:  # thresholded relabelling (ours): CRR-MC's filter needs R = 0 off success
  threshold: 0.5  # [R >= 0.5], not the paper's R (docs/training.md)
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
  methods: [bc, tgr_and_sup]
hydra:
  sweep:
    dir: multirun/pipeline/beyond_mixed
  sweeper:
    params:
      task: box,insertion
      supervision.timestep_share: 0,0.25,0.5,1
      supervision.timestep_cost: 4,8
      seed: 0,1,2
