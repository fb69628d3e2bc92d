# What a 2-core CPU machine does in minutes to an hour.
defaults:
  - schema
  - _self_

name: cpu
demo_episodes: 10
episodes: 1000     # dataset size (see docs/datasets.md for the time it takes here)
workers: 2
train_steps: 20000       # srl-train updates (about 10 min here at batch 256)
train_batch: 256
train_eval_every: 5000
train_eval_episodes: 20
train_checkpoint_every: 1000
reward_steps: 3000    # srl-reward: gradient steps per reward model (at most)
reward_batch: 256
