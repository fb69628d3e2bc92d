"""The two 64x64 cameras (front and in-hand) and the fast software-rendering settings.

Default MuJoCo settings (4x MSAA on a 640x480 buffer, shadows, reflections) make a 64x64
llvmpipe frame cost ~120 ms; the settings here bring it to ~4 ms (notes/dm_control.md).
"""

from __future__ import annotations

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable

FRONT, HAND = "front_close", "in_hand"
CAMERAS = (FRONT, HAND)

# The pinch site in the Jaco hand body frame; the in-hand camera looks at it.
_PINCH_IN_HAND_FRAME = np.array([0.015, 0.0024, -0.193])
_HAND_CAMERA_POS = np.array([-0.08, 0.0, -0.07])


def add_hand_camera(task: composer.Task, size: int) -> None:
    """Mounts a camera on the hand body, aimed at the pinch point between the fingers."""
    if HAND in task.task_observables:
        return
    hand_body = task.hand.mjcf_model.find("body", "hand")
    # MuJoCo cameras look along their local -z axis.
    z = _HAND_CAMERA_POS - _PINCH_IN_HAND_FRAME
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    camera = hand_body.add(
        "camera", name=HAND, pos=_HAND_CAMERA_POS, fovy=80.0, xyaxes=np.concatenate([x, y])
    )
    task.task_observables[HAND] = observable.MJCFCamera(camera, height=size, width=size)


def configure_cameras(task: composer.Task, *, size: int, enabled: bool) -> None:
    """Sets both cameras to ``size`` x ``size`` with fast rendering, or disables them.

    Must run before the ``composer.Environment`` is built (it edits the MJCF model).
    """
    add_hand_camera(task, size)
    visual = task.root_entity.mjcf_model.visual
    visual.quality.offsamples = 0  # no MSAA
    visual.quality.shadowsize = 0
    getattr(visual, "global").offwidth = size
    getattr(visual, "global").offheight = size
    for name in CAMERAS:
        cam = task.task_observables[name]
        cam.enabled = enabled
        cam.configure(
            height=size, width=size, render_flag_overrides={"reflection": False, "shadow": False}
        )
