# TGR-and-sup (ours): TGR's terms (eq. 3-4) on the demonstrations with an episode label
# only, sup-demo's (eq. 7) on those with per-step labels (D_0), flat 0 on D_U: both kinds
# of label at once (supervision=mixed; with episode supervision it is TGR).
defaults:
  - schema
  - _self_

method: tgr_and_sup
t0: null        # null: the task's task.tgr_t0 (srl.config.resolve_defaults)
t0_mode: step   # step: rows t >= t0 are positive | end: the last t0 rows
balance: true
