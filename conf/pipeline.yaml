# srl-pipeline's primary config: srl's composed configuration (config.yaml) with the
# built-in default, experiment=quickstart (lift, features, scale=quick; GT, BC, TGR-i and
# sup-and-flat in one job). `srl-pipeline experiment=fig3_episode_level` etc. replace it.
defaults:
  - config
  - override experiment: quickstart
  - _self_

hydra:
  callbacks:
    sweep_report:   # srl-report over a multirun's folder once its jobs are done
      _target_: srl.pipeline.callbacks.SweepReport
