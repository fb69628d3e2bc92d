# The built-in default of `srl-pipeline` (`make run`): the whole pipeline, four methods,
# in under 30 minutes on a 2-core CPU with features (docs/results/pipeline.md: the timing).
defaults:
  - schema
  - _self_

name: quick
demo_episodes: 5
episodes: 300      # dataset size: 2.5-4 minutes to generate here with 2 workers
workers: 2
train_steps: 10000       # srl-train updates per method (crr_mc, features: 4-9 min here)
train_batch: 256
train_eval_every: 2500
report_episodes: 0  # srl-pipeline: the last training evaluation is the figure
train_eval_episodes: 10
train_checkpoint_every: 2500
train_compile: false     # eager: the figures in docs/results/pipeline.md were made so
train_precision: fp32     # the figures in docs/results/pipeline.md were made so
reward_steps: 1000    # srl-reward: gradient steps per reward model (at most)
reward_batch: 256
episode_probability: 0.0625      # the annotators, the paper's: D_E p = 1/16,
timestep_probability: 0.0078125  # D_0 p = 1/128,
validation_fraction: 0.025       # V 2.5% of D
