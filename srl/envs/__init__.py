"""srl's simulated robot: Jaco manipulation tasks as TorchRL environments, with experts,
the observation layout (:mod:`srl.envs.layout`) and its transforms (:mod:`srl.envs.transforms`,
:mod:`srl.envs.embedding`).

Importing this package sets ``MUJOCO_GL=egl`` unless it is already set (see
:mod:`srl.envs.gl`); import it before anything else that imports dm_control.
"""

from srl.envs.gl import configure_backend

configure_backend()

from srl.envs.embedding import FrozenEmbedding  # noqa: E402
from srl.envs.jaco_env import OBS_TYPES, JacoEnv, make_env  # noqa: E402
from srl.envs.layout import (  # noqa: E402
    FEATURES_KEY,
    HAND_FRAME_KEY,
    PIXEL_EMBEDDING_KEY,
    PIXEL_KEYS,
    PROPRIO_DIM,
    PROPRIO_KEY,
    features_dim,
    hand_frame_dim,
)
from srl.envs.policies import ExpertPolicy  # noqa: E402
from srl.envs.tasks import PAPER_TASKS, TASKS, get_task  # noqa: E402
from srl.envs.transforms import HandFrame, hand_frame_terms  # noqa: E402

__all__ = [
    "FEATURES_KEY",
    "HAND_FRAME_KEY",
    "OBS_TYPES",
    "PAPER_TASKS",
    "PIXEL_EMBEDDING_KEY",
    "PIXEL_KEYS",
    "PROPRIO_DIM",
    "PROPRIO_KEY",
    "TASKS",
    "ExpertPolicy",
    "FrozenEmbedding",
    "HandFrame",
    "JacoEnv",
    "features_dim",
    "get_task",
    "hand_frame_dim",
    "hand_frame_terms",
    "make_env",
]
