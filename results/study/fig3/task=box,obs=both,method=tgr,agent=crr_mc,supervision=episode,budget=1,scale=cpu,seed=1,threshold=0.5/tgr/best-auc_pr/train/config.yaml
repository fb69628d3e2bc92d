agent:
  name: crr_mc
  model:
    hidden_dims:
    - 256
    - 256
    actor_std: 0.1
    hand_frame: true
    critic: categorical
    num_atoms: 51
    v_min: 0.0
    v_max: 25.0
  optim:
    lr: 0.0003
    lr_schedule: cosine
    clip_norm: null
  target_update: soft
  tau: 0.005
  hard_interval: 100
  loss:
    weight: binary
    advantage: mean
    beta: 1.0
    max_weight: 20.0
    num_action_samples: 4
    num_qvalue_nets: 1
    target_ensemble: min
    encoder_update: critic
    return_weight: 1.0
    advantage_q: return
    critic_folds: 1
  policy: actor
  cwp_samples: 4
generate:
  backend: local
  frames_per_batch: 200
  shard_steps: 20000
  ray: {}
  portable: true
task:
  name: box
  max_steps: 400
  steps_after_success: 20
  success_hold: 5
  tgr_t0: 150
obs:
  env: both
  reward: pixels
  policy: features
  image_size: 64
  encoder: null
  policy_frames: 1
scale:
  name: cpu
  demo_episodes: 10
  episodes: 1000
  workers: 2
  train_steps: 30000
  train_batch: 512
  train_eval_every: 5000
  train_eval_episodes: 20
  train_checkpoint_every: 1000
  train_compile: true
  train_precision: auto
  reward_steps: 3000
  reward_batch: 256
  reward_pixel_steps: 1500
  reward_pixel_batch: 64
  reward_pixel_precision: auto
  episode_probability: 0.5
  timestep_probability: 0.125
  validation_fraction: 0.1
  report_episodes: 50
reward:
  method: tgr
  regularizer: best
  candidates:
  - pu
  - nnpu
  - trail
  eta: 0.5
  nnpu_beta: 0.0
  trail_frames: 10
  trail_weight: 1.0
  t0: 150
  t0_mode: step
  iterations: 2
  combine: distill
  learned: false
  flat_weight: 1.0
  ot_demos: 10
  ot_reg: 0.05
  ot_beta: 5.0
  ot_input: features
  balance: true
  lr: 0.0001
  weight_decay: 0.0
  steps: null
  batch_size: null
  eval_every: 200
  patience: 10
  metric: auc_pr
  hidden_dims:
  - 256
  - 256
  augment: true
  pixel_channels: 32
  pixel_precision: auto
  threshold: 0.5
  relabel: true
  progress: true
  threads: 1
supervision:
  kind: episode
  budget: 1
  probability: 0.5
  reward_fraction: 0.5
  validation_fraction: 0.1
  timestep_share: 0.5
  timestep_cost: 8.0
  episodes: 64
  rounds: 4
  ensemble: 3
  chooser: disagreement
  member: tgr
  member_t0: 150
  member_steps: 300
  member_batch: 128
  member_obs: features
pipeline:
  methods:
  - tgr
  stages:
  - generate
  - annotate
  - reward
  - relabel
  - train
  - ope
  - evaluate
  - report
  skip: []
  force: []
  report_episodes: 50
  report_seed: 3000
  records: results/study/fig3
  share: multirun/shared
  select:
    metrics:
    - precision
    - f_score
    - auc_pr
    grid:
      lr:
      - 0.0001
      - 0.0003
      batch_size: null
      weight_decay: null
      steps: null
      t0: null
      iterations: null
      regularizer:
      - pu
      - nnpu
      - trail
      eta: null
      flat_weight: null
  ope:
    enabled: false
    signal: learned
    steps: 5000
    batch: 256
    lr: 0.0003
    target_update: soft
    tau: 0.005
    hard_interval: 100
    hidden_dims: null
data:
  root: data/avx2
  seed: 0
  name: box-both-cpu-seed0
  verify: true
train:
  dataset: /tmp/frozen5/multirun/pipeline/fig3_episode_level/task=box,obs=both,method=tgr,agent=crr_mc,supervision=episode,budget=1,scale=cpu,seed=1,threshold=0.5/tgr/candidates/lr=0.0001/relabel/dataset
  episodes: null
  steps: 30000
  batch: 512
  eval_every: 5000
  eval_episodes: 20
  eval_seed: 1000
  checkpoint_every: 1000
  gt_dir: null
  logger: csv
  wandb_project: null
  wandb_mode: offline
  log_every: 100
  progress: true
  threads: 1
  compile: true
  precision: auto
behaviour:
  success_band:
  - 0.3
  - 0.7
  suboptimal:
  - 0.2
  - 0.05
  noise:
  - 0.05
  - 0.01
  pushes:
  - 1.5
  - 0.5
  pauses:
  - 0.0
  - 0.0
seed: 1
device: cpu
gamma: 0.99
