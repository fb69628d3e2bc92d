# @package _global_
# Beside Fig. 3: the paper's CRR (agent=crr: Wang et al.'s TD critic, exp weights) with GT
# rewards on the paper's four tasks, three seeds, so that every table shows both it and
# crr_mc, the CRR variant the study's methods train with (docs/results/training.md).
#   srl-pipeline -m experiment=fig3_paper_crr                             # the paper's scale (GPU)
#   srl-pipeline -m experiment=fig3_paper_crr scale=cpu obs=both pipeline.records=results/study/fig3
defaults:
  - override /obs: pixels
  - override /scale: paper
  - override /supervision: episode
  - override /agent: crr  # the paper's CRR (Wang et al.), beside crr_mc's Fig. 3
  - _self_

data:
  seed: 0
pipeline:
  share: multirun/shared  # a stage another cell finished with the same hash is copied (docs/pipeline.md)
  methods: [gt]
hydra:
  sweep:
    dir: multirun/pipeline/fig3_paper_crr
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      seed: 0,1,2
