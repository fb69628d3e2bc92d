# A Ray cluster through hydra-ray-launcher (the `ray` extra: `pip install -e .[ray]`; its
# requirements pin cloudpickle<3, srl works with either). On one machine: ray_local.
# One Ray task per sweep point (docs/cluster.md):
#   ray start --head   (then `ray start --address=HEAD:6379` on the workers)
#   srl-pipeline -m hydra/launcher=ray_cluster experiment=fig3_episode_level
defaults:
  - ray
  - _self_

ray:
  init:
    address: auto          # join the running cluster (null starts a local one)
  remote:
    num_cpus: 8
    num_gpus: 1
