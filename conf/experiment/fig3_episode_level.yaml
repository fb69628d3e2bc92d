# @package _global_
# Paper Fig. 3: CRR with rewards learned from episode-level annotations (SQIL, ORIL, TGR,
# TGR-i), against GT and BC, on the paper's four tasks from pixels, three seeds; with two
# baselines of ours, constant (R = 1) and gt_demos (the true reward on D_E only).
#   srl-pipeline -m experiment=fig3_episode_level                        # the paper's scale (GPU)
#   srl-pipeline -m experiment=fig3_episode_level scale=cpu obs=both \
#       pipeline.records=results/study/fig3     # here: pixel rewards, feature policies
#   srl-pipeline -m experiment=fig3_episode_level task=lift obs=features scale=cpu   # a CPU look
# Seeds share one dataset per task (data.seed=0): annotations, nets and batches vary.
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
  select:  # Sec. 4.4: per metric, the best reward model on V trains a policy (docs/pipeline.md)
    metrics: [precision, f_score, auc_pr]
    grid:
      lr: [1e-4, 3e-4]
      regularizer: [pu, nnpu, trail]  # ORIL's (eq. 2's PU variants and TRAIL)
hydra:
  sweep:
    dir: multirun/pipeline/fig3_episode_level
  sweeper:
    params:
      task: box,insertion,slide,stack_banana
      pipeline.methods: "[gt],[bc],[sqil],[oril],[tgr],[tgr_i],[constant],[gt_demos]"
      seed: 0,1,2
