# sup-demo (eq. 7, L_sup on D_E): supervised on D_0's per-step labels (needs supervision=timestep).
defaults:
  - schema
  - _self_

method: sup_demo
balance: true    # positives and negatives of D_0 each fill half of every batch (the paper: one expectation over D_0)
