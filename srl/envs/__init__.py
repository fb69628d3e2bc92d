"""srl's simulated robot: Jaco manipulation tasks as TorchRL environments, with experts.

Importing this package sets ``MUJOCO_GL=egl`` unless it is already set (see
:mod:`srl.envs.gl`); import it before anything else that imports dm_control.
"""

from srl.envs.gl import configure_backend

configure_backend()

from srl.envs.jaco_env import OBS_TYPES, PIXEL_KEYS, JacoEnv, make_env  # noqa: E402
from srl.envs.policies import ExpertPolicy  # noqa: E402
from srl.envs.tasks import PAPER_TASKS, TASKS, get_task  # noqa: E402

__all__ = [
    "OBS_TYPES",
    "PAPER_TASKS",
    "PIXEL_KEYS",
    "TASKS",
    "ExpertPolicy",
    "JacoEnv",
    "get_task",
    "make_env",
]
