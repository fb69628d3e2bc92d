# constant (ours, a baseline the paper lacks): R = 1 on every step, nothing annotated or
# learned. Where CRR with it matches CRR-GT, the task does not test the reward.
defaults:
  - schema
  - _self_

method: constant
