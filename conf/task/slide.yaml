# The `slide` task (srl.envs.tasks.TASKS["slide"]).
defaults:
  - schema
  - _self_

name: slide
max_steps: 400            # truncation (the paper's 400 steps)
steps_after_success: 20   # termination delay after being solved
success_hold: 5           # consecutive successful steps that count as solved
# TGR's t0 (reward.t0 of tgr and tgr_i, step mode), selected on V as the paper does:
# slide-features-cpu-seed0, seed 0, 1x: V AUC-PR 0.22, 0.28, 0.38, 0.20, 0.07 at t0 = 50, 75, 100, 125, 150 (docs/results/rewards.md, "t0").
tgr_t0: 100
