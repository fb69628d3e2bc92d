# The `stack_banana` task (srl.envs.tasks.TASKS["stack_banana"]).
defaults:
  - schema
  - _self_

name: stack_banana
max_steps: 400            # truncation (the paper's 400 steps)
steps_after_success: 20   # termination delay after being solved
success_hold: 5           # consecutive successful steps that count as solved
# TGR's t0 (reward.t0 of tgr and tgr_i, step mode), selected on V as the paper does:
# stack_banana-features-cpu-seed0, seed 0, 1x: V AUC-PR 0.36, 0.49, 0.44 at t0 = 150, 175, 200 (docs/results/rewards.md, "t0").
tgr_t0: 175
