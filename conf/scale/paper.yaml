# The paper's setting (Konyushkova et al. 2020): for a GPU.
defaults:
  - schema
  - _self_

name: paper
demo_episodes: 50
episodes: 8000     # the paper's dataset size per task
workers: 16
reward_steps: 20000   # srl-reward: gradient steps per reward model (at most)
reward_batch: 1024
