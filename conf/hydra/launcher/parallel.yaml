# Jobs of a multirun in parallel on this machine (joblib's loky processes): two at once,
# one per core. `srl-pipeline -m hydra/launcher=parallel reward=gt,tgr_i seed=0,1`
# A sweep's jobs that share a dataset wait for the first to generate it (a file lock).
defaults:
  - joblib
  - _self_

n_jobs: 2
backend: loky
prefer: processes
