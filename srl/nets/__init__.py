"""Small torch modules shared by the reward nets and the agents: MLPs, encoders, heads."""

from srl.nets.actor import (
    BoundedMeanNormal,
    ClampedTanhNormal,
    FixedStdHead,
    TanhGaussianHead,
    make_actor,
)
from srl.nets.critic import CategoricalQValueHead, QValueHead, make_critic
from srl.nets.encoders import (
    EMBEDDING_KEY,
    FEATURES_KEY,
    PIXEL_KEYS,
    PROPRIO_KEY,
    FeatureEncoder,
    PixelEncoder,
    RandomShift,
    hand_frame_terms,
    make_encoder,
)
from srl.nets.mlp import make_mlp

__all__ = [
    "BoundedMeanNormal",
    "FixedStdHead",
    "EMBEDDING_KEY",
    "FEATURES_KEY",
    "PIXEL_KEYS",
    "PROPRIO_KEY",
    "CategoricalQValueHead",
    "ClampedTanhNormal",
    "FeatureEncoder",
    "PixelEncoder",
    "QValueHead",
    "RandomShift",
    "TanhGaussianHead",
    "make_actor",
    "make_critic",
    "hand_frame_terms",
    "make_encoder",
    "make_mlp",
]
