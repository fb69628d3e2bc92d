"""Small torch modules shared by the reward nets and the agents: MLPs, encoders, heads.

They read the observation layout of :mod:`srl.envs.layout`.
"""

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
    FeatureEncoder,
    PixelEncoder,
    RandomShift,
    make_encoder,
)
from srl.nets.mlp import make_mlp

__all__ = [
    "BoundedMeanNormal",
    "FixedStdHead",
    "EMBEDDING_KEY",
    "CategoricalQValueHead",
    "ClampedTanhNormal",
    "FeatureEncoder",
    "PixelEncoder",
    "QValueHead",
    "RandomShift",
    "TanhGaussianHead",
    "make_actor",
    "make_critic",
    "make_encoder",
    "make_mlp",
]
