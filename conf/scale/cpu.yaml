# What a 2-core CPU machine does in minutes to an hour.
defaults:
  - schema
  - _self_

name: cpu
demo_episodes: 10
episodes: 1000     # dataset size (see docs/datasets.md for the time it takes here)
workers: 2
reward_steps: 3000    # srl-reward: gradient steps per reward model (at most)
reward_batch: 256
