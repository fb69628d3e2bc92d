"""A frozen encoder's embedding of the cameras, as a TorchRL transform on envs and batches.

:class:`FrozenEmbedding` writes ``pixel_embedding`` (:data:`~srl.envs.layout.PIXEL_EMBEDDING_KEY`)
from ``pixels_front`` and ``pixels_hand``: the same key, from the same encoder, that a
dataset's embedding cache (:mod:`srl.data.embeddings`) holds, so a policy trained on the
cache acts from the same input in the env.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, Unbounded

from srl.envs.layout import PIXEL_EMBEDDING_KEY, PIXEL_KEYS
from srl.envs.transforms import ObservationTransform

__all__ = ["FrozenEmbedding"]


class FrozenEmbedding(ObservationTransform):
    """Writes ``encoder(*images)`` of an observation's cameras, never training the encoder.

    The encoder runs in eval mode under ``torch.no_grad``; its parameters are frozen
    (``requires_grad=False``) when the transform is built. On an env (after each reset and
    step), on sampled batches (the root observation and the one under ``"next"``) and on
    any TensorDict called with it.

    Args:
        encoder: maps the uint8 HWC images of ``in_keys``, each ``(*batch, H, W, 3)``, to
            ``(*batch, out_dim)`` float32; it has an ``out_dim`` attribute.
        in_keys: the camera keys, in the order ``encoder`` takes them.
        out_key: where the embedding goes.

    Examples:
        >>> from tensordict import TensorDict
        >>> class Mean(nn.Module):  # a stand-in encoder: each camera's mean colour
        ...     out_dim = 6
        ...     def forward(self, *images):
        ...         return torch.cat([i.float().mean((-3, -2)) for i in images], -1)
        >>> image = torch.full((2, 8, 8, 3), 255, dtype=torch.uint8)
        >>> td = TensorDict(pixels_front=image, pixels_hand=image, batch_size=[2])
        >>> FrozenEmbedding(Mean())(td)["pixel_embedding"].shape
        torch.Size([2, 6])
    """

    def __init__(
        self,
        encoder: nn.Module,
        in_keys: Sequence[NestedKey] = PIXEL_KEYS,
        out_key: NestedKey = PIXEL_EMBEDDING_KEY,
    ) -> None:
        out_dim = getattr(encoder, "out_dim", None)
        if isinstance(out_dim, bool) or not isinstance(out_dim, int) or out_dim < 1:
            raise ValueError(
                f"FrozenEmbedding needs an encoder with an integer out_dim >= 1, got {out_dim!r}."
            )
        super().__init__(in_keys=list(in_keys), out_keys=[out_key])
        self.encoder = encoder.eval()
        for parameter in self.encoder.parameters():
            parameter.requires_grad_(False)
        self.out_dim = out_dim

    def train(self, mode: bool = True) -> FrozenEmbedding:
        """The transform's mode; the encoder stays in eval mode (no augmentation, ever)."""
        super().train(mode)
        self.encoder.eval()
        return self

    @torch.no_grad()
    def _apply_transform(self, *images: torch.Tensor) -> torch.Tensor:
        return self.encoder(*images).float()

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        missing = [key for key in self.in_keys if key not in observation_spec.keys(True, True)]
        if missing:
            raise ValueError(
                f"FrozenEmbedding reads {self.in_keys}, but the observation spec has no "
                f'{missing} (make the env with obs="pixels" or "both").'
            )
        image = observation_spec[self.in_keys[0]]
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*image.shape[:-3], self.out_dim), dtype=torch.float32, device=image.device
        )
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(encoder={type(self.encoder).__name__}, "
            f"out_dim={self.out_dim}, in_keys={self.in_keys}, out_key={self.out_keys[0]})"
        )
