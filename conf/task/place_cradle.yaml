# The `place_cradle` task (srl.envs.tasks.TASKS["place_cradle"]).
defaults:
  - schema
  - _self_

name: place_cradle
max_steps: 400            # truncation (the paper's 400 steps)
steps_after_success: 20   # termination delay after being solved
success_hold: 5           # consecutive successful steps that count as solved
# TGR's t0 (reward.t0 of tgr and tgr_i, step mode): not selected for this task; lift's value.
tgr_t0: 150
