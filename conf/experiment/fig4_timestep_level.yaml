# @package _global_
# Paper Fig. 4: CRR with rewards learned from timestep-level annotations (sup-demo,
# sup-and-flat: D_0, p = scale.timestep_probability, per-step labels), against GT and BC.
#   srl-pipeline -m experiment=fig4_timestep_level                      # the paper's scale (GPU)
#   srl-pipeline -m experiment=fig4_timestep_level scale=cpu obs=both pipeline.records=results/study/fig4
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
  select:  # Sec. 4.4: per metric, the best reward model on V trains a policy (docs/pipeline.md)
    metrics: [precision, f_score, auc_pr]
    grid:
      lr: [1e-4, 3e-4]
hydra:
  sweep:
    dir: multirun/pipeline/fig4_timestep_level
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      pipeline.methods: "[gt],[bc],[sup_demo],[sup_and_flat]"
      seed: 0,1,2
