# ORIL (eq. 2): a classifier of D_E (1) against D_U (0), regularised.
defaults:
  - schema
  - _self_

method: oril
regularizer: best          # best | none | pu | nnpu | trail (best: fit candidates, keep the best on V)
candidates: [pu, nnpu, trail]
eta: 0.5                   # PU class prior: the share of D_U that looks like D_E, in (0, 1)
nnpu_beta: 0.0
trail_frames: 10           # TRAIL: the first rows of each episode form the constraining set
trail_weight: 1.0
