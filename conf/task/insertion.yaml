# The `insertion` task (srl.envs.tasks.TASKS["insertion"]).
defaults:
  - schema
  - _self_

name: insertion
max_steps: 400            # truncation (the paper's 400 steps)
steps_after_success: 20   # termination delay after being solved
success_hold: 5           # consecutive successful steps that count as solved
