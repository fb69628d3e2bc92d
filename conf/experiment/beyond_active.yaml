# @package _global_
# Beyond the paper (issue 20.5): which episodes to annotate. Under a budget of episodes shown
# to the annotator (supervision=active), chosen by a reward ensemble's disagreement or at
# random (the same rounds and counts), TGR and BC on box and insertion, three seeds; GT, which
# reads no annotation, once per task and seed in experiment=beyond_active_gt.
#   srl-pipeline -m experiment=beyond_active                             # the paper's scale (GPU)
#   srl-study --figures beyond_active -- supervision.member_obs=features  # here: scale=cpu obs=both
# (with obs=both the ensemble may read features, ~100x cheaper per row than pixels).
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: active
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
    dir: multirun/pipeline/beyond_active
  sweeper:
    params:
      task: box,insertion
      pipeline.methods: "[bc],[tgr]"
      supervision.chooser: random,disagreement
      supervision.episodes: 32,64,128
      seed: 0,1,2
