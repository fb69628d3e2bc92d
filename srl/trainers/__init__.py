"""Offline training on TorchRL's ``Trainer``: the collector shim, hooks, agents, factory."""

from srl.trainers.agents import Agent, make_agent
from srl.trainers.collector import OfflineCollector
from srl.trainers.hooks import (
    BatchTransforms,
    Checkpoint,
    Evaluation,
    FrameHistory,
    LRSchedule,
    ReturnToGo,
    RNGState,
    SampleBatch,
    TargetUpdate,
    UpdateStepper,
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
from srl.trainers.update import NonFiniteLossError, UpdateStep

__all__ = [
    "Agent",
    "BatchTransforms",
    "Checkpoint",
    "DatasetNotReadyError",
    "Evaluation",
    "FrameHistory",
    "UpdateStepper",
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
    "UpdateStep",
    "check_dataset",
    "make_agent",
    "make_offline_trainer",
    "write_summary",
]
