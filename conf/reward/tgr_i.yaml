# TGR-i (eq. 5-7): TGR on halves A and B, then i rounds of co-training refinement;
# the model is the mean of R^A_i and R^B_i (combine: mean) or one model trained on all
# of D with their cross-applied labels (combine: distill).
defaults:
  - schema
  - _self_

method: tgr_i
t0: 150
t0_mode: step
iterations: 2
combine: mean
