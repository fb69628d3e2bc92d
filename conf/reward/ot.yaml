# OT labelling, ours after OTR (Luo et al., 2023): each step's reward from the optimal
# coupling between its episode and the demonstrations of D_E; no reward net
# (srl.rewards.ot). R = exp(-ot_beta * the step's transport cost), in (0, 1].
# It compares the standardised next states that ot_input names, whatever obs.reward says:
#   features:  features and proprio (a dataset made with obs=features or obs=both)
#   embedding: a frozen pixel encoder's embedding of the cameras and proprio, as
#              obs.policy=embedding reads them; needs obs.encoder (an srl-reward run's
#              reward_model.pt with obs.reward=pixels, or an srl-encoder run's encoder.pt)
#              and a dataset with cameras; the embeddings are cached beside the dataset, e.g.
#   srl-reward task=lift reward=ot reward.ot_input=embedding obs.encoder=runs/srl-encoder/lift
defaults:
  - schema
  - _self_

method: ot
ot_demos: 10   # at most this many demonstrations compared per episode (a seeded draw)
ot_reg: 0.05   # Sinkhorn's entropic regularisation
ot_beta: 5.0
ot_input: features  # features | embedding
