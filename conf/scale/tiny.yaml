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
report_episodes: 0  # the last training evaluation is the figure
train_eval_episodes: 1
train_checkpoint_every: 50
train_compile: false     # tests: compiling costs more than the run
train_precision: fp32     # tests
reward_steps: 40      # srl-reward: gradient steps per reward model (at most)
reward_batch: 32
episode_probability: 0.0625      # the annotators, the paper's: D_E p = 1/16,
timestep_probability: 0.0078125  # D_0 p = 1/128,
validation_fraction: 0.025       # V 2.5% of D
