# The `insertion` task (srl.envs.tasks.TASKS["insertion"]).
defaults:
  - schema
  - _self_

name: insertion
max_steps: 400            # truncation (the paper's 400 steps)
steps_after_success: 20   # termination delay after being solved
success_hold: 5           # consecutive successful steps that count as solved
# TGR's t0 (reward.t0 of tgr and tgr_i, step mode), selected on V as the paper does:
# insertion-features-cpu-seed0, seed 0, 1x: V AUC-PR 0.23, 0.26, 0.28, 0.36, 0.31 at t0 = 150, 200, 225, 250, 275 (docs/results/rewards.md, "t0").
tgr_t0: 250
