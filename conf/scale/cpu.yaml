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
train_eval_episodes: 20
train_checkpoint_every: 1000
train_compile: true      # 1.2-1.6x the updates/s of eager (docs/results/speed.md), 7-60 s to compile
train_precision: auto     # bf16 where the CPU has it natively (AMX, AVX512-BF16), else fp32 (docs/results/speed.md)
reward_steps: 3000    # srl-reward: gradient steps per reward model (at most)
reward_batch: 256
reward_pixel_steps: 1500   # pixel reward nets (conv, ~100x a feature MLP per row): less
reward_pixel_batch: 64     # (5-9 min per model here with other jobs: docs/results/rewards.md)
