# srl: the composed configuration. Each group decides one thing and never reads another
# group's internals; values every stage shares sit at the top level.
defaults:
  - pipeline: schema  # srl-pipeline's methods and stages (values below; first: reward=compare sets one)
  - data: schema      # where datasets live (srl.config.DataConfig; values below)
  - train: schema     # srl-train (srl.trainers.TrainConfig; values below)
  - task: box       # box | insertion | slide | stack_banana | lift | place_cradle
  - obs: pixels     # pixels | features | both: what the env emits and the nets read
  - scale: cpu      # tiny (tests) | cpu (this 2-core machine) | paper (a GPU)
  - generate: local # local (worker processes here) | ray (TorchRL's RayCollector)
  - agent: crr      # crr (Wang et al.'s CRR) | crr_mc (our variant, what the presets use) | bc | d4pg
  - reward: tgr_i   # tgr_i | tgr | oril | sqil | sup_and_flat | sup_demo | gt (srl-reward) | compare (srl-pipeline)
  - supervision: episode  # episode (D_E) | timestep (D_0, step labels); how many: the scale's
  - _self_
  # Pinned overrides for a paper figure (conf/experiment/): after _self_, so they win.
  # srl-pipeline composes conf/pipeline.yaml, whose default is experiment=quickstart.
  - experiment: null

seed: 0             # every random draw: data, annotations, training, evaluation
device: cpu         # torch device for training and relabelling
gamma: 0.99         # discount of the critic and of returns-to-go

# Where datasets live; a dataset's name says what made it.
data:
  root: data
  seed: ${seed}   # the generator's seed; pin it (data.seed=0) to share one dataset across seeds
  name: ${task.name}-${obs.env}-${scale.name}-seed${data.seed}
  verify: true    # srl-train and srl-reward check every file's sha256 on open (false: skip)

# `srl-generate`: the behaviour mix (srl.data.behaviour.BehaviourConfig); each pair is
# (value at the start of the dataset, value at its end).
behaviour:
  success_band: [0.3, 0.7]
  suboptimal: [0.2, 0.05]
  noise: [0.05, 0.01]   # Gaussian action noise, fraction of each action bound (<= 0.05)
  pushes: [1.5, 0.5]    # mean external pushes per episode
  pauses: [0.0, 0.0]    # mean pauses per episode (off: their labels don't follow from the state)


# `srl-train`: offline RL on a dataset whose ("next", "reward") is already relabelled
# (a relabelled copy from srl-reward, or a dataset written with rewards).
train:
  dataset: ${data.root}/${data.name}
  episodes: null        # optional JSON list of episode ids to train on (e.g. D_E for BC)
  steps: ${scale.train_steps}
  batch: ${scale.train_batch}
  eval_every: ${scale.train_eval_every}
  eval_episodes: ${scale.train_eval_episodes}
  eval_seed: 1000       # evaluation env seed: every checkpoint sees the same start states
  checkpoint_every: ${scale.train_checkpoint_every}
  logger: csv           # csv | tensorboard | wandb (offline) | none
  log_every: 100        # updates between logged losses
  progress: true        # tqdm bar
  threads: 1            # torch threads
  compile: ${scale.train_compile}   # torch.compile the whole update (the cpu scale: on)
  precision: ${scale.train_precision}  # the agent's nets: fp32 | bf16 autocast | auto (bf16 where native; the cpu scale)
resume: false           # srl-train: continue from the run directory's last checkpoint

# srl-reward: what every reward group shares from the scale (the rest: conf/reward/)
reward:
  pixel_precision: ${scale.reward_pixel_precision}  # pixel reward nets' convs: fp32 | bf16 autocast | auto (bf16 where native; the cpu scale)

# `srl-demo` (what `make run` runs until the full pipeline exists): the scripted expert
# on the composed task, its success rate, and a PNG strip of both cameras.
demo:
  episodes: ${scale.demo_episodes}
  noise: 0.0          # Gaussian action noise, as a fraction of each action bound
  frames: 8           # frames in the PNG strip, spread over the first episode
  zoom: 3             # nearest-neighbour upscaling of the 64x64 frames in the strip

# `srl-pipeline`: which methods a job runs and which stages (srl.pipeline.PipelineConfig).
# (pipeline.methods, left to its schema's null: [bc] with agent=bc, else [reward.method];
# reward=compare, the built-in default, sets it to [gt, bc, tgr_i, sup_and_flat].)
pipeline:
  stages: [generate, annotate, reward, relabel, train, ope, evaluate, report]
  skip: []            # e.g. [generate]: use the dataset at data.root/data.name as it is
  force: []           # stages to run again even when their done.json matches
  report_episodes: ${scale.report_episodes}  # each policy's figure: final weights on this many episodes (0: the last training evaluation)
  report_seed: 3000   # their env seed: never train.eval_seed (the training evaluations)
  records: null       # e.g. results/study/fig3: keep each finished method's records there, skip recorded ones
  share: null         # e.g. multirun/shared: copy a stage another job folder finished with the same hash
  select:            # reward-model selection on V (paper Sec. 4.4; srl.config.pipeline.SelectConfig)
    metrics: []       # e.g. [precision, f_score, auc_pr]: per metric, the grid's best reward model trains a policy
    grid:             # the values to try (null: as the reward group sets it); candidates: the product of those a method reads
      lr: null        # e.g. [1e-4, 3e-4, 1e-3]; also batch_size, weight_decay, steps (all methods)
      t0: null        # TGR, TGR-i; iterations: TGR-i
      regularizer: null  # ORIL: e.g. [pu, nnpu, trail]; eta: its PU prior
  ope:                # off-policy evaluation, no rollouts (srl.config.pipeline.OPEConfig; docs/ope.md)
    enabled: false    # true: the ope stage fits FQE of each final policy; result.json gets ope
    signal: learned   # learned (the relabelled reward) | validation (V's step labels only)
    steps: 5000       # FQE gradient steps (batch, lr, target_update, tau, hard_interval, hidden_dims: the schema's)


# The methods a job runs, joined by "+" (srl.pipeline.job_methods), for run_name.
run_methods: ${srl_methods:${oc.select:pipeline.methods,null},${reward.method},${agent.name}}
# A run's folder names the group choices, the methods, the supervision budget and the seed,
# the relabelling's threshold where one applies (srl_relabel), then any other override of the command line (the keys named here are left out of it).
run_name: task=${hydra:runtime.choices.task},obs=${hydra:runtime.choices.obs},method=${run_methods},agent=${srl_agent:${agent.name},${run_methods}},supervision=${srl_supervision:${supervision.kind},${run_methods}},budget=${supervision.budget},scale=${scale.name},seed=${seed}${srl_relabel:${reward.threshold},${run_methods},${reward.learned}}${srl_extra:${hydra:job.override_dirname}}

hydra:
  callbacks:
    output_dir_check:  # an output folder that cannot be written: exit 2 saying so
      _target_: srl.cli.checks.OutputDirCheck
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [task, obs, reward, agent, supervision, supervision.budget, scale, seed,
                       experiment, generate, pipeline.methods, pipeline.stages, pipeline.skip,
                       pipeline.force, pipeline.records, pipeline.share, data.root, train.progress, reward.progress,
                       reward.threshold, resume]
  run:
    dir: runs/${hydra:job.name}/${run_name}
  sweep:
    dir: multirun/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${run_name}
