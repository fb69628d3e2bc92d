"""Reward-model quality on a validation set, and model selection by it (paper Sec. 4.4).

Classification metrics match scikit-learn; :func:`reward_quality` bundles them.
"""

from srl.metrics.classification import auc_pr, f_score, precision, recall, roc_auc
from srl.metrics.reward_quality import METRICS, Metric, RewardQuality, reward_quality, step_labels
from srl.metrics.selection import pearson, select_best

__all__ = [
    "METRICS",
    "Metric",
    "RewardQuality",
    "auc_pr",
    "f_score",
    "pearson",
    "precision",
    "recall",
    "reward_quality",
    "roc_auc",
    "select_best",
    "step_labels",
]
