# Seconds: for tests.
defaults:
  - schema
  - _self_

name: tiny
demo_episodes: 1
episodes: 6        # dataset size: seconds to generate
workers: 2
train_steps: 200         # srl-train: seconds
train_batch: 32
train_eval_every: 0       # final evaluation only
train_eval_episodes: 1
train_checkpoint_every: 50
train_compile: false     # tests: compiling costs more than the run
train_precision: fp32     # tests
reward_steps: 40      # srl-reward: gradient steps per reward model (at most)
reward_batch: 32
