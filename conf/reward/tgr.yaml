# TGR (eq. 3-4): demonstrations 0 up to t0 and 1 after, unlabelled data 0.
defaults:
  - schema
  - _self_

method: tgr
t0: null        # null: the task's task.tgr_t0 (srl.config.resolve_defaults); each task sets its own (conf/task)
t0_mode: step    # step: rows t >= t0 are positive (the paper's wording) | end: the last t0 rows
