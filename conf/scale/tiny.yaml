# Seconds: for tests.
defaults:
  - schema
  - _self_

name: tiny
demo_episodes: 1
episodes: 6        # dataset size: seconds to generate
workers: 2
