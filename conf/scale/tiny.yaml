# Seconds: for tests.
defaults:
  - schema
  - _self_

name: tiny
demo_episodes: 1
episodes: 6        # dataset size: seconds to generate
workers: 2
reward_steps: 40      # srl-reward: gradient steps per reward model (at most)
reward_batch: 32
