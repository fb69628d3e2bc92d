# `srl-generate generate=ray`: the same workers as TorchRL RayCollector actors, for users
# who outgrow one machine. Each worker is one remote collector; episodes are reassembled
# and written by the driver, so the dataset is identical to the local backend's.
#
#   ray start --head                      # on the head node, then `ray start --address=...`
#   srl-generate task=box scale=paper generate=ray generate.ray.init.address=auto
#
# `ray` holds RayCollector's own options: `init` goes to ray.init(), `remote` to each
# actor's ray.remote() (num_cpus, num_gpus, memory); other keys go to RayCollector as-is.
defaults:
  - schema
  - _self_

backend: ray
frames_per_batch: 200
shard_steps: 20000
portable: true    # each actor checks it was started pinned (a cluster of your own: put
                  # srl.data.portable.PORTABLE_ENV in generate.ray.init.runtime_env.env_vars)
ray:
  init:               # ray.init() keyword arguments; add others with +generate.ray.init.KEY=...
    address: null     # `auto` joins a running cluster; null starts a local one
  remote:
    num_cpus: 1       # one CPU per worker: each worker renders with one llvmpipe thread
