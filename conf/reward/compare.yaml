# @package _global_
# Not a method: srl-pipeline's built-in comparison, GT, BC, TGR-i and sup-and-flat in
# one job (edit the list here, or pass pipeline.methods=[...]). Its reward options are TGR-i's, so reward.* overrides apply
# to every method of the comparison; choosing any method (reward=oril) runs that alone.
defaults:
  - /reward/tgr_i@reward
  - _self_

pipeline:
  methods: [gt, bc, tgr_i, sup_and_flat]
