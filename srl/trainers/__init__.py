"""Offline training on TorchRL's ``Trainer``: the collector shim, hooks, agents, factory."""

from srl.trainers.agents import Agent, make_agent
from srl.trainers.collector import OfflineCollector
from srl.trainers.hooks import (
    Checkpoint,
    Evaluation,
    FiniteLossStepper,
    LRSchedule,
    NonFiniteLossError,
    ReturnToGo,
    RNGState,
    SampleBatch,
    TargetUpdate,
)
from srl.trainers.offline import (
    DatasetNotReadyError,
    ProgressBar,
    ResumeError,
    TrainConfig,
    check_dataset,
    make_offline_trainer,
    write_summary,
)

__all__ = [
    "Agent",
    "Checkpoint",
    "DatasetNotReadyError",
    "Evaluation",
    "FiniteLossStepper",
    "LRSchedule",
    "NonFiniteLossError",
    "OfflineCollector",
    "ProgressBar",
    "RNGState",
    "ResumeError",
    "ReturnToGo",
    "SampleBatch",
    "TargetUpdate",
    "TrainConfig",
    "check_dataset",
    "make_agent",
    "make_offline_trainer",
    "write_summary",
]
