# GT: the true success of the next state (the upper bound; CRR-GT's reward).
defaults:
  - schema
  - _self_

method: gt
learned: false   # true: train a classifier on D's true labels instead (a learned ceiling)
