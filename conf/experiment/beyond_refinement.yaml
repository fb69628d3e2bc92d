# @package _global_
# Beyond the paper (issue 20.1): the refinement of TGR-i (eq. 5-6) applied to ORIL, ours
# (reward=oril_i), against ORIL, TGR and TGR-i, on box and insertion, three seeds, with GT and BC.
#   srl-pipeline -m experiment=beyond_refinement                         # the paper's scale (GPU)
#   srl-study --figures beyond_refinement                                # here: scale=cpu obs=both, with records
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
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
    dir: multirun/pipeline/beyond_refinement
  sweeper:
    params:
      task: box,insertion
      pipeline.methods: "[gt],[bc],[oril],[oril_i],[tgr],[tgr_i]"
      seed: 0,1,2
