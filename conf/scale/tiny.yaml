# Seconds: for tests.
defaults:
  - schema
  - _self_

name: tiny
demo_episodes: 1
