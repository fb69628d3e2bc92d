# sup-demo (eq. 8): supervised on D_0's per-step labels (needs supervision=timestep).
defaults:
  - schema
  - _self_

method: sup_demo
balance: true    # positives and negatives of D_0 each fill half of every batch
