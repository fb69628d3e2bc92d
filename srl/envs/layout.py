"""The observation layout every srl package reads: keys, sizes and where each term sits.

:class:`~srl.envs.JacoEnv` writes observations in this layout, datasets store it
(:mod:`srl.data.schema`), and the encoders, reward nets and transforms read it; it is
defined here only.
"""

from __future__ import annotations

__all__ = [
    "FEATURES_KEY",
    "GOAL_FEATURES",
    "GOAL_GRIP",
    "HAND_FRAME_KEY",
    "IMAGE_SIZE",
    "OBS_KEYS",
    "PIXEL_EMBEDDING_KEY",
    "PIXEL_KEYS",
    "PROPRIO_DIM",
    "PROPRIO_HAND_ROTATION",
    "PROPRIO_KEY",
    "PROP_FEATURES",
    "PROP_GRIP",
    "PROP_QUATERNION",
    "features_dim",
    "hand_frame_dim",
]

#: The two cameras' uint8 HWC images, front then in-hand.
PIXEL_KEYS = ("pixels_front", "pixels_hand")
#: Side of the square camera images by default.
IMAGE_SIZE = 64

PROPRIO_KEY = "proprio"
#: ``proprio``: sin and cos of the 6 arm joint angles (12), arm joint velocities (6),
#: finger joint positions (3) and velocities (3), the pinch site's position (3) and its
#: rotation matrix (9, row-major).
PROPRIO_DIM = 36
#: Where the pinch site's rotation matrix sits in ``proprio``: the hand's frame.
PROPRIO_HAND_ROTATION = slice(27, 36)

FEATURES_KEY = "features"
#: ``features`` per prop: position (3), quaternion ``(w, x, y, z)`` (4), linear and
#: angular velocity (6), position minus the grip point (3).
PROP_FEATURES = 16
PROP_QUATERNION = slice(3, 7)
PROP_GRIP = slice(13, 16)
#: ``features`` per goal point, after all props: position (3), minus the grip point (3).
GOAL_FEATURES = 6
GOAL_GRIP = slice(3, 6)

#: The :class:`~srl.envs.transforms.HandFrame` terms: ``features`` in the hand's frame.
HAND_FRAME_KEY = "hand_frame"

#: A frozen pixel encoder's embedding of both cameras (:class:`srl.envs.FrozenEmbedding` on
#: the env, the cache of :mod:`srl.data.embeddings` on a dataset): what an
#: ``obs.policy=embedding`` policy reads, with ``proprio``. Its size is the encoder's.
PIXEL_EMBEDDING_KEY = "pixel_embedding"

#: The observation keys an env of each ``obs`` type writes (and a dataset of it stores).
OBS_KEYS = {
    "pixels": (*PIXEL_KEYS, PROPRIO_KEY),
    "features": (PROPRIO_KEY, FEATURES_KEY),
    "both": (*PIXEL_KEYS, PROPRIO_KEY, FEATURES_KEY),
}


def features_dim(num_props: int, num_goals: int) -> int:
    """Size of ``features`` for a task with ``num_props`` props and ``num_goals`` goal points.

    Examples:
        >>> features_dim(1, 1)  # lift: one brick, one target point
        22
    """
    if num_props < 0 or num_goals < 0:
        raise ValueError(f"need num_props >= 0 and num_goals >= 0, got {num_props}, {num_goals}.")
    return PROP_FEATURES * num_props + GOAL_FEATURES * num_goals


def hand_frame_dim(features_size: int, num_props: int) -> int:
    """Size of the hand-frame terms of a ``features`` vector of ``features_size``.

    Per prop 12 (its rotation relative to the hand, 9, and its grip-point vector, 3), per
    goal point 3 (its grip-point vector).

    Raises:
        ValueError: ``features_size`` is not ``num_props`` props and whole goal points.

    Examples:
        >>> hand_frame_dim(22, 1)
        15
    """
    goals, rest = divmod(features_size - PROP_FEATURES * num_props, GOAL_FEATURES)
    if num_props < 0 or goals < 0 or rest:
        raise ValueError(
            f"features of size {features_size} do not hold {num_props} props "
            f"({PROP_FEATURES} each) and whole goal points ({GOAL_FEATURES} each)."
        )
    return num_props * (9 + 3) + goals * 3
