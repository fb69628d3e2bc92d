"""Offline RL losses: CRR (the paper's agent), BC (its baseline), D4PG (the supplementary's),
and FQE, the off-policy evaluation of a trained policy."""

from srl.objectives.actor_critic import NOT_RELABELLED, ActorCriticLoss
from srl.objectives.bc import BCLoss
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
from srl.objectives.d4pg import D4PGConfig, D4PGLoss
from srl.objectives.distributional import categorical_projection
from srl.objectives.fqe import FQELoss
from srl.objectives.policy import ActorPolicy

__all__ = [
    "BASELINE_FNS",
    "NOT_RELABELLED",
    "WEIGHT_FNS",
    "ActorCriticLoss",
    "ActorPolicy",
    "BCLoss",
    "CRRConfig",
    "CRRLoss",
    "CriticWeightedPolicy",
    "D4PGConfig",
    "D4PGLoss",
    "FQELoss",
    "bc_weight",
    "binary_weight",
    "categorical_projection",
    "exp_weight",
    "max_baseline",
    "mean_baseline",
]
