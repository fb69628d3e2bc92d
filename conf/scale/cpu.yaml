# What a 2-core CPU machine does in minutes to an hour.
defaults:
  - schema
  - _self_

name: cpu
demo_episodes: 10
