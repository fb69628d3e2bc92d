# srl: the composed configuration. Each group decides one thing and never reads another
# group's internals; values every stage shares sit at the top level.
defaults:
  - task: box       # box | insertion | slide | stack_banana | lift | place_cradle
  - obs: pixels     # pixels | features | both: what the env emits and the nets read
  - scale: cpu      # tiny (tests) | cpu (this 2-core machine) | paper (a GPU)
  - reward: tgr_i   # tgr_i | tgr | oril | sqil | sup_and_flat | sup_demo | gt (srl-reward)
  - supervision: episode  # episode (D_E, p=1/16) | timestep (D_0, p=1/128, step labels)
  - _self_

seed: 0
device: cpu

# Where datasets live; a dataset's name says what made it.
data:
  root: data
  name: ${task.name}-${obs.env}-${scale.name}-seed${seed}

# `srl-generate`: the behaviour mix (srl.data.behaviour.BehaviourConfig); each pair is
# (value at the start of the dataset, value at its end).
behaviour:
  success_band: [0.3, 0.7]
  suboptimal: [0.2, 0.05]
  noise: [0.05, 0.01]   # Gaussian action noise, fraction of each action bound (<= 0.05)
  pushes: [1.5, 0.5]    # mean external pushes per episode
  pauses: [0.0, 0.0]    # mean pauses per episode (off: their labels don't follow from the state)

# How generation writes (not what): batch per worker and steps per shard on disk.
generate:
  frames_per_batch: 200
  shard_steps: 20000

# `srl-demo` (what `make run` runs until the full pipeline exists): the scripted expert
# on the composed task, its success rate, and a PNG strip of both cameras.
demo:
  episodes: ${scale.demo_episodes}
  noise: 0.0          # Gaussian action noise, as a fraction of each action bound
  frames: 8           # frames in the PNG strip, spread over the first episode
  zoom: 3             # nearest-neighbour upscaling of the 64x64 frames in the strip

hydra:
  job:
    chdir: false
  run:
    dir: runs/${hydra:job.name}/task=${hydra:runtime.choices.task},obs=${hydra:runtime.choices.obs},scale=${hydra:runtime.choices.scale},seed=${seed}
  sweep:
    dir: multirun/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: task=${hydra:runtime.choices.task},obs=${hydra:runtime.choices.obs},scale=${hydra:runtime.choices.scale},seed=${seed}
