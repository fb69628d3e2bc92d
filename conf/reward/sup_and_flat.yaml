# sup-and-flat (eq. 8): D_0's per-step labels plus flat 0 on D_U (needs supervision=timestep).
defaults:
  - schema
  - _self_

method: sup_and_flat
balance: true
