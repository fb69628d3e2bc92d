# The paper's setting (Konyushkova et al. 2020): for a GPU.
defaults:
  - schema
  - _self_

name: paper
demo_episodes: 50
episodes: 8000     # the paper's dataset size per task
workers: 16
train_steps: 1000000     # srl-train updates
train_batch: 1024        # the paper's batch (its lr 1e-4: agent=crr has it; crr_mc: agent.optim.lr=1e-4)
train_eval_every: 50000
report_episodes: 50  # srl-pipeline: final weights on 50 episodes of pipeline.report_seed, never used to select
train_eval_episodes: 50
train_checkpoint_every: 10000
train_compile: false     # untested on a GPU (no GPU here)
train_precision: auto     # bf16 on a GPU that has it (untested here)
reward_steps: 20000   # srl-reward: gradient steps per reward model (at most)
reward_batch: 1024
reward_pixel_precision: auto   # bf16 on a GPU that has it (untested here)
episode_probability: 0.0625      # the annotators, the paper's: D_E p = 1/16,
timestep_probability: 0.0078125  # D_0 p = 1/128,
validation_fraction: 0.025       # V 2.5% of D
