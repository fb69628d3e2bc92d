# The `lift` task (srl.envs.tasks.TASKS["lift"]).
defaults:
  - schema
  - _self_

name: lift
max_steps: 400            # truncation (the paper's 400 steps)
steps_after_success: 20   # termination delay after being solved
success_hold: 5           # consecutive successful steps that count as solved
# TGR's t0 (reward.t0 of tgr and tgr_i, step mode), selected on V as the paper does:
# lift-features-cpu-seed0, seed 0, 1x: V AUC-PR 0.31, 0.33, 0.76, 0.25 at t0 = 50, 100, 150, 200 (docs/results/rewards.md, "t0").
tgr_t0: 150
