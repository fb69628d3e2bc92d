"""Offline RL losses: CRR (the paper's agent) and its critic-weighted policy."""

from srl.objectives.crr import (
    BASELINE_FNS,
    WEIGHT_FNS,
    CriticWeightedPolicy,
    CRRConfig,
    CRRLoss,
    bc_weight,
    binary_weight,
    exp_weight,
    max_baseline,
    mean_baseline,
)
from srl.objectives.distributional import categorical_projection

__all__ = [
    "BASELINE_FNS",
    "WEIGHT_FNS",
    "CRRConfig",
    "CRRLoss",
    "CriticWeightedPolicy",
    "bc_weight",
    "binary_weight",
    "categorical_projection",
    "exp_weight",
    "max_baseline",
    "mean_baseline",
]
