# Active annotation (ours, issue 20.5): the annotator is shown `episodes` episodes of D minus
# V and says whether each succeeded; successes join D_E, shown failures stay in D_U. Round 0
# shows random ones; each later round trains `ensemble` small reward models on what is
# annotated so far and shows the episodes they disagree on most (srl.rewards.active).
# chooser=random shows random ones in the same rounds: the baseline. The annotations are
# episode-level: every episode-level reward method and BC read them.
defaults:
  - schema
  - _self_

kind: active
episodes: 64             # the budget: episodes shown (successes and failures alike)
rounds: 4                # round 0 random, then rounds - 1 chosen by the ensemble
ensemble: 3              # reward models whose disagreement chooses (>= 2)
chooser: disagreement    # disagreement | random (the baseline: same rounds and counts)
member: tgr              # tgr | oril: the ensemble's episode-level method
member_t0: ${task.tgr_t0}  # TGR's t0: the task's
member_steps: 300        # gradient steps per ensemble model and round
member_batch: 128
member_obs: ${obs.reward}  # what the ensemble reads (obs=both: features is much cheaper)
reward_fraction: 0.5
validation_fraction: ${scale.validation_fraction}  # V: the scale's share of D, as the other kinds
