# Behaviour cloning: the NLL of the logged actions (run it on D_E via train.episodes);
# with the default fixed sigma (actor_std) that is an MSE on the actions.
defaults:
  - schema
  - _self_

name: bc
hidden_dims: [256, 256]
actor_std: 0.1        # null: tanh-Gaussian with learned sigma | a float: fixed-sigma Gaussian (fraction of the half range)
hand_frame: true       # features: also the object terms in the hand's frame (srl.nets.encoders.hand_frame_terms)
pixel_precision: fp32   # pixels: the conv trunk's arithmetic, fp32 | bf16 (autocast; ~2x an update on an AMX CPU)
lr: 3e-4
lr_schedule: cosine   # constant | cosine (decays to 0 over train.steps)
clip_norm: null        # global gradient-norm clip (null: none)
policy: actor
