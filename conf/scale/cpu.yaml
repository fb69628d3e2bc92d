# What a 2-core CPU machine does in minutes to an hour.
defaults:
  - schema
  - _self_

name: cpu
demo_episodes: 10
episodes: 1000     # dataset size (docs/results/datasets.md: the time it takes)
workers: 2
train_steps: 30000       # srl-train updates (crr_mc on lift features: 30-40 min here at batch 512)
train_batch: 512         # crr_mc-GT on lift: 78, 62, 74% at 512 against 74, 62, 58% at 256 (docs/results/training.md)
train_eval_every: 5000
report_episodes: 50  # srl-pipeline: final weights on 50 episodes of pipeline.report_seed, never used to select
train_eval_episodes: 20
train_checkpoint_every: 1000
train_compile: true      # 1.2-1.6x the updates/s of eager (docs/results/speed.md), 7-60 s to compile
train_precision: auto     # bf16 where the CPU has it natively (AMX, AVX512-BF16), else fp32 (docs/results/speed.md)
reward_steps: 3000    # srl-reward: gradient steps per reward model (at most)
reward_batch: 256
reward_pixel_steps: 1500   # pixel reward nets (conv, ~100x a feature MLP per row): less
reward_pixel_batch: 64     # (5-9 min per model here with other jobs: docs/results/rewards.md)
reward_pixel_precision: auto   # bf16 where the CPU has it natively, else fp32: 2.5x the training steps/s, 1.9x the scoring rows/s of fp32 on an AVX512-BF16 EPYC (docs/rewards.md)
# The annotators (the supervision group reads these). The paper drew 181-371 demonstrations,
# 16-47 timestep-annotated episodes and a V of 59-101 episodes from a 4000-episode D; its
# p = 1/16, 1/128 and 2.5% give 15, 2 and 12 on this 500-episode D. Raised so the counts
# approach the paper's (about 120, 30 and 50; srl-report --annotations gives them per task),
# keeping half of D's successes unlabelled in D_U:
episode_probability: 0.5
timestep_probability: 0.125
validation_fraction: 0.1
