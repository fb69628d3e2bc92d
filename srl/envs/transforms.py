"""Observation transforms on the layout of :mod:`srl.envs.layout`, for envs and batches alike.

:class:`HandFrame` writes the object features in the hand's frame, the inputs the experts
act on; :func:`hand_frame_terms` is the same computation on plain tensors.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from srl.envs.layout import (
    FEATURES_KEY,
    GOAL_FEATURES,
    GOAL_GRIP,
    HAND_FRAME_KEY,
    PROP_FEATURES,
    PROP_GRIP,
    PROP_QUATERNION,
    PROPRIO_HAND_ROTATION,
    PROPRIO_KEY,
    hand_frame_dim,
)

__all__ = ["HandFrame", "ObservationTransform", "hand_frame_terms", "quaternion_to_matrix"]


def _quadratic_terms() -> Tensor:
    """``(16, 9)``: row-major rotation entries as quadratic forms of ``(w, x, y, z)``: entry
    ``k`` is ``identity[k] + sum_ij C[4i + j, k] q_i q_j`` (the textbook formula, term by term)."""
    w, x, y, z = range(4)
    terms = [
        [(-2, y, y), (-2, z, z)], [(2, x, y), (-2, z, w)], [(2, x, z), (2, y, w)],
        [(2, x, y), (2, z, w)], [(-2, x, x), (-2, z, z)], [(2, y, z), (-2, x, w)],
        [(2, x, z), (-2, y, w)], [(2, y, z), (2, x, w)], [(-2, x, x), (-2, y, y)],
    ]  # fmt: skip
    table = torch.zeros(16, 9)
    for k, entry in enumerate(terms):
        for coefficient, i, j in entry:
            table[4 * i + j, k] += coefficient
    return table


_QUADRATIC = _quadratic_terms()
_IDENTITY = torch.eye(3).reshape(9)


def quaternion_to_matrix(q: Tensor) -> Tensor:
    """``(..., 4)`` unit quaternions ``(w, x, y, z)`` to ``(..., 3, 3)`` rotation matrices.

    As one small matmul of the quaternion's outer product (a batch's hand-frame terms
    took a third of a feature batch's sampling time as 30 elementwise ops).

    Examples:
        >>> quaternion_to_matrix(torch.tensor([1.0, 0.0, 0.0, 0.0]))
        tensor([[1., 0., 0.],
                [0., 1., 0.],
                [0., 0., 1.]])
        >>> quaternion_to_matrix(torch.tensor([0.0, 0.0, 0.0, 1.0]))[0]  # 180 deg about z
        tensor([-1.,  0.,  0.])
    """
    outer = (q.unsqueeze(-1) * q.unsqueeze(-2)).flatten(-2)  # (..., 4, 4) -> (..., 16)
    flat = _IDENTITY.to(q) + outer @ _QUADRATIC.to(q)  # (..., 9)
    return flat.reshape(*q.shape[:-1], 3, 3)


def hand_frame_terms(features: Tensor, proprio: Tensor, num_props: int) -> Tensor:
    """The object features in the hand's frame, computed from the observation.

    Per prop its rotation relative to the hand (``R_hand^T R_prop``, 9, row-major) and its
    grip-point vector in the hand's frame (3); then per goal point its grip-point vector in
    the hand's frame (3): ``(*batch, hand_frame_dim(features_size, num_props))``. The
    experts act on these quantities (grasp yaw, approach offsets), which in the world
    frame are products of inputs an MLP has to learn; see docs/results/learnability.md
    ("hand-frame inputs": lift BC 35 → 42 of 50).

    Args:
        features: ``(*batch, features_size)``, the layout of :mod:`srl.envs.layout`.
        proprio: ``(*batch, PROPRIO_DIM)``; its :data:`~srl.envs.layout.PROPRIO_HAND_ROTATION`
            entries are the hand's (pinch site's) rotation matrix.
        num_props: how many props ``features`` describes before its goal points.

    Examples:
        >>> hand_frame_terms(torch.zeros(4, 22), torch.zeros(4, 36), 1).shape
        torch.Size([4, 15])
    """
    hand_frame_dim(features.shape[-1], num_props)  # refuses a features size that does not fit
    rotation = proprio[..., PROPRIO_HAND_ROTATION]
    hand_t = rotation.reshape(*proprio.shape[:-1], 3, 3).transpose(-1, -2)  # (*batch, 3, 3)
    columns, vectors = [], []
    for i in range(num_props):
        prop = features[..., PROP_FEATURES * i : PROP_FEATURES * (i + 1)]
        columns.append(quaternion_to_matrix(prop[..., PROP_QUATERNION]))  # (*batch, 3, 3)
        vectors.append(prop[..., PROP_GRIP])
    for start in range(PROP_FEATURES * num_props, features.shape[-1], GOAL_FEATURES):
        vectors.append(features[..., start : start + GOAL_FEATURES][..., GOAL_GRIP])
    # every prop rotation and every vector (as a column) through one matmul with hand_t
    product = hand_t @ torch.cat([*columns, torch.stack(vectors, -1)], -1)  # (*batch, 3, C)
    parts = [
        product[..., 3 * i : 3 * (i + 1)].flatten(-2) for i in range(num_props)
    ]  # (*batch, 9) each, row-major
    parts.append(product[..., 3 * num_props :].transpose(-1, -2).flatten(-2))  # (*batch, 3V)
    return torch.cat(parts, -1)


class ObservationTransform(Transform):
    """A transform that writes one key computed from its ``in_keys`` (``_apply_transform``),
    alike on an env (after each reset and step) and on a replay buffer's batches (the root
    observation, and the one under ``"next"`` where the batch holds it)."""

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        values = [next_tensordict.get(key, None) for key in self.in_keys]
        if any(value is None for value in values):
            if self.missing_tolerance:
                return next_tensordict
            missing = [key for key, value in zip(self.in_keys, values) if value is None]
            raise KeyError(f"{self}: {missing} not found in tensordict {next_tensordict}")
        next_tensordict.set(self.out_keys[0], self._apply_transform(*values))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Batch path: the root observation, and the next one where the batch holds it."""
        self._call(tensordict)
        next_tensordict = tensordict.get("next", None)
        if next_tensordict is not None and all(
            key in next_tensordict.keys(include_nested=True) for key in self.in_keys
        ):
            self._call(next_tensordict)
        return tensordict

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)


class HandFrame(ObservationTransform):
    """Writes :func:`hand_frame_terms` of an observation's ``features`` and ``proprio``.

    A TorchRL transform: on an env (``TransformedEnv``, after each reset and step), on a
    replay buffer's sampled batches (``rb.append_transform``: both the root observation
    and the one under ``"next"``) and on any TensorDict called with it. The encoders then
    read ``hand_frame`` as one more vector.

    Args:
        num_props: how many props ``features`` describes (``JacoEnv.num_props``).
        in_keys: the ``features`` and ``proprio`` keys, in that order.
        out_key: where the terms go.

    Examples:
        >>> from srl.envs import make_env
        >>> from torchrl.envs import TransformedEnv
        >>> base = make_env("lift", obs="features", seed=0)
        >>> env = TransformedEnv(base, HandFrame(base.num_props))
        >>> env.observation_spec["hand_frame"].shape
        torch.Size([15])
        >>> env.rollout(3)["next", "hand_frame"].shape
        torch.Size([3, 15])
        >>> env.close()
    """

    def __init__(
        self,
        num_props: int,
        in_keys: Sequence[NestedKey] = (FEATURES_KEY, PROPRIO_KEY),
        out_key: NestedKey = HAND_FRAME_KEY,
    ) -> None:
        if isinstance(num_props, bool) or not isinstance(num_props, int) or num_props < 0:
            raise ValueError(f"num_props must be an integer >= 0, got {num_props!r}.")
        if len(in_keys) != 2:
            raise ValueError(f"HandFrame reads two keys (features, proprio), got {in_keys!r}.")
        super().__init__(in_keys=list(in_keys), out_keys=[out_key])
        self.num_props = num_props

    def _apply_transform(self, features: Tensor, proprio: Tensor) -> Tensor:
        return hand_frame_terms(features, proprio, self.num_props)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        features_key, _ = self.in_keys
        missing = [key for key in self.in_keys if key not in observation_spec.keys(True, True)]
        if missing:
            raise ValueError(
                f"HandFrame reads {self.in_keys}, but the observation spec has no {missing} "
                '(make the env with obs="features" or "both").'
            )
        features = observation_spec[features_key]
        size = hand_frame_dim(features.shape[-1], self.num_props)
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*features.shape[:-1], size), dtype=features.dtype, device=features.device
        )
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num_props={self.num_props}, in_keys={self.in_keys}, "
            f"out_key={self.out_keys[0]})"
        )
