# A SLURM cluster through submitit (hydra-submitit-launcher): one job per sweep point, each
# on one GPU. Edit partition/account for your cluster, or override them on the command line:
#   srl-pipeline -m hydra/launcher=slurm hydra.launcher.partition=gpu experiment=fig3_episode_level
# `submitit_local` runs the same code path on this machine (what the tests use).
defaults:
  - submitit_slurm
  - _self_

timeout_min: 720           # the paper's scale: about 1M CRR updates per method
cpus_per_task: 8           # generation workers and data loading
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 64
nodes: 1
partition: null            # your cluster's GPU partition
account: null
qos: null
array_parallelism: 64      # at most this many jobs of the sweep at once
max_num_timeout: 3         # a preempted/timed-out job is requeued; its train stage resumes
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
additional_parameters: {}  # e.g. {constraint: a100}
setup: []                  # shell lines run before each job, e.g. ["module load cuda"]
