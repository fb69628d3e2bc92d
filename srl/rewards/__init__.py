"""Semi-supervised reward learning (paper Sec. 3.2-3.3): methods, models, relabelling.

``make_reward_method(cfg).fit(annotate(dataset, ...))`` gives a :class:`RewardModel`;
:class:`RewardRelabel` writes its reward into ``("next", "reward")`` wherever TorchRL runs.
"""

from srl.rewards.config import METHODS, REGULARIZERS, T0_MODES, RewardConfig
from srl.rewards.ground_truth import GroundTruthReward
from srl.rewards.labels import T0Error, flat_labels, tgr_labels
from srl.rewards.methods import METHOD_CLASSES, RewardMethod, make_reward_method
from srl.rewards.models import (
    DemoLookupReward,
    MeanReward,
    NetReward,
    RewardInputError,
    RewardModel,
    load_reward_model,
)
from srl.rewards.nets import RewardHead
from srl.rewards.pools import Pool, RowCache
from srl.rewards.sweep import best_run, sweep_qualities
from srl.rewards.training import TrainResult, TrainSettings, train_reward
from srl.rewards.transform import RewardRelabel

__all__ = [
    "METHODS",
    "METHOD_CLASSES",
    "REGULARIZERS",
    "T0_MODES",
    "DemoLookupReward",
    "GroundTruthReward",
    "MeanReward",
    "NetReward",
    "Pool",
    "RewardConfig",
    "RewardHead",
    "RewardInputError",
    "RewardMethod",
    "RewardModel",
    "RewardRelabel",
    "RowCache",
    "T0Error",
    "TrainResult",
    "TrainSettings",
    "flat_labels",
    "load_reward_model",
    "best_run",
    "make_reward_method",
    "sweep_qualities",
    "tgr_labels",
    "train_reward",
]
