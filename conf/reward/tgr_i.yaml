# TGR-i (eq. 5-6): TGR on halves A and B, then i rounds of co-training refinement;
# the model is one more trained on all of D with the last pair's cross-applied labels
# (combine: distill), or the mean of R^A_i and R^B_i (combine: mean); the paper says neither.
defaults:
  - schema
  - _self_

method: tgr_i
t0: null           # null: the task's task.tgr_t0 (srl.config.resolve_defaults); each task sets its own (conf/task)
t0_mode: step
iterations: 2
combine: distill
