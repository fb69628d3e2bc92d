# The env emits both cameras; the reward net reads pixels, and the policy reads a frozen
# pixel encoder's embedding of the cameras (cached once per dataset, beside it, and
# computed by the env's FrozenEmbedding when evaluating) with proprio: a pixel policy at
# a feature policy's cost. obs.encoder names the encoder: an srl-reward run's
# reward_model.pt (obs.reward=pixels), e.g.
#   obs.encoder=runs/srl-reward/<run>/reward=gt,supervision=episode,budget=1/reward_model.pt
defaults:
  - schema
  - _self_

env: pixels
reward: pixels
policy: embedding
image_size: 64
encoder: null
