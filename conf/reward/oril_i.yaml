# ORIL-i, ours: the paper's refinement (eq. 5-6, TGR-i's) with ORIL (eq. 2) on halves A and B
# as iteration 0, then i rounds of co-training; the final model as TGR-i's (combine).
# The paper names the refinement of other methods as future work (Sec. 6).
defaults:
  - schema
  - _self_

method: oril_i
regularizer: best          # each half's iteration 0 fits the candidates and keeps its best on V
candidates: [pu, nnpu, trail]
eta: 0.5
nnpu_beta: 0.0
trail_frames: 10
trail_weight: 1.0
iterations: 2
combine: distill
