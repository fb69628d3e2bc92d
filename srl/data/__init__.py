"""Logged trajectory datasets: generation, on-disk storage (TED memmaps) and loading."""

from srl.data.annotate import AnnotationError, Annotations, annotate
from srl.data.dataset import EpisodeSubsetSampler, TrajectoryDataset
from srl.data.export import to_d3rlpy
from srl.data.schema import HIDDEN_KEYS, SCHEMA_VERSION, Manifest, observation_keys
from srl.data.storage import DatasetError, TrajectoryStorage
from srl.data.writer import ShardWriter, episode_record

__all__ = [
    "AnnotationError",
    "Annotations",
    "HIDDEN_KEYS",
    "SCHEMA_VERSION",
    "DatasetError",
    "EpisodeSubsetSampler",
    "Manifest",
    "ShardWriter",
    "TrajectoryDataset",
    "TrajectoryStorage",
    "annotate",
    "episode_record",
    "observation_keys",
    "to_d3rlpy",
]
