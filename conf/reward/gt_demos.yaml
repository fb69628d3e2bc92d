# gt_demos (ours, a baseline the paper lacks): the true reward on D_E's steps and 0 on
# every other step, nothing learned; the learned methods should beat it by using D_U.
defaults:
  - schema
  - _self_

method: gt_demos
