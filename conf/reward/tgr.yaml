# TGR (eq. 3-4): demonstrations 0 up to t0 and 1 after, unlabelled data 0.
defaults:
  - schema
  - _self_

method: tgr
t0: ${task.tgr_t0}  # shared by all episodes; each task sets its own (conf/task)
t0_mode: step    # step: rows t >= t0 are positive (the paper's wording) | end: the last t0 rows
