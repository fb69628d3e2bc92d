# OT labelling, ours after OTR (Luo et al., 2023): each step's reward from the optimal
# coupling between its episode and the demonstrations of D_E, on feature rows; no reward
# net (srl.rewards.ot). R = exp(-ot_beta * the step's transport cost), in (0, 1].
defaults:
  - schema
  - _self_

method: ot
ot_demos: 10   # at most this many demonstrations compared per episode (a seeded draw)
ot_reg: 0.05   # Sinkhorn's entropic regularisation
ot_beta: 5.0
