# SQIL (eq. 1): reward 1 on every step of D_E, 0 elsewhere; memorised, nothing learned.
defaults:
  - schema
  - _self_

method: sqil
