# The sweep's jobs as Ray tasks on a local Ray instance, started for the sweep
# (hydra-ray-launcher, the `ray` extra): two at once, one core each.
#   srl-pipeline -m hydra/launcher=ray_local reward=gt,tgr_i
# For a cluster, hydra/launcher=ray_cluster.
defaults:
  - ray
  - _self_

ray:
  init:
    address: null          # start a local instance
    num_cpus: 2
    include_dashboard: false
  remote:
    num_cpus: 1
