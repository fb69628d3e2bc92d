"""The hand-frame terms written out by hand in numpy, to test srl's torch version against."""

from __future__ import annotations

import numpy as np

from srl.envs.control import quat_to_mat


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_observation(rng: np.random.Generator, num_props: int, num_goals: int):
    """One ``(features, proprio)`` pair in JacoEnv's layout, as float64 numpy arrays."""
    hand = random_rotation(rng)
    proprio = np.concatenate([rng.normal(size=27), hand.flatten()])
    props = []
    for _ in range(num_props):
        quat = rng.normal(size=4)
        props.append(np.r_[rng.normal(size=3), quat / np.linalg.norm(quat), rng.normal(size=9)])
    goals = [rng.normal(size=6) for _ in range(num_goals)]
    return np.concatenate([*props, *goals]), proprio


def expected_terms(features: np.ndarray, proprio: np.ndarray, num_props: int) -> np.ndarray:
    """The hand-frame terms written out with srl.envs.control's numpy quaternion."""
    hand = proprio[27:36].reshape(3, 3)
    rotations, vectors = [], []
    for i in range(num_props):
        prop = features[16 * i : 16 * (i + 1)]
        rotations.append((hand.T @ quat_to_mat(prop[3:7])).flatten())
        vectors.append(hand.T @ prop[13:16])
    for start in range(16 * num_props, len(features), 6):
        vectors.append(hand.T @ features[start + 3 : start + 6])
    return np.concatenate([*rotations, *vectors])
