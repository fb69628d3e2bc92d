"""Reward heads: observations of the next state to one logit, built from :mod:`srl.nets`.

Features: standardised ``features`` and ``proprio`` into an MLP. Pixels: the shared conv
encoder over both cameras plus a proprio MLP (``srl.nets.PixelEncoder``), then an MLP.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from srl.envs.layout import FEATURES_KEY, PIXEL_KEYS, PROPRIO_DIM, PROPRIO_KEY
from srl.nets import FeatureEncoder, PixelEncoder, make_mlp

__all__ = ["RewardHead", "input_keys"]


def input_keys(obs: str) -> tuple[str, ...]:
    """The observation keys a reward head reads, in the order ``forward`` takes them."""
    if obs == "pixels":
        return (*PIXEL_KEYS, PROPRIO_KEY)
    if obs == "features":
        return (FEATURES_KEY, PROPRIO_KEY)
    raise ValueError(f"obs={obs!r} is not allowed; choose one of: pixels, features.")


class RewardHead(nn.Module):
    """Next-state observations to the logit of R(s); ``sigmoid`` of it is in [0, 1].

    Float inputs (``features``, ``proprio``) are standardised with buffers that
    :meth:`set_normalization` fills from the training rows, so they travel with the
    weights.

    Args:
        obs: ``"features"`` or ``"pixels"``.
        features_dim: size of ``features`` (features only).
        proprio_dim: size of ``proprio``.
        hidden_dims: widths of the MLP after the encoder.
        augment: random shifts of the images in training mode (pixels only).
        channels, feature_dim: the pixel encoder's width and image-feature size.
        precision: the pixel encoder's conv arithmetic (:class:`~srl.nets.PixelEncoder`).

    Examples:
        >>> head = RewardHead("features", features_dim=4)
        >>> head(torch.zeros(5, 4), torch.zeros(5, 36)).shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        obs: str,
        *,
        features_dim: int | None = None,
        proprio_dim: int = PROPRIO_DIM,
        hidden_dims: Sequence[int] = (256, 256),
        augment: bool = True,
        channels: int = 32,
        feature_dim: int = 50,
        precision: str = "fp32",
    ) -> None:
        super().__init__()
        self.obs = obs
        self.keys = input_keys(obs)
        self.register_buffer("proprio_mean", torch.zeros(proprio_dim))
        self.register_buffer("proprio_std", torch.ones(proprio_dim))
        if obs == "features":
            if features_dim is None:
                raise ValueError('RewardHead("features") needs features_dim.')
            self.register_buffer("features_mean", torch.zeros(features_dim))
            self.register_buffer("features_std", torch.ones(features_dim))
            self.encoder: nn.Module = FeatureEncoder(features_dim, proprio_dim, embed_dim=None)
        else:
            self.encoder = PixelEncoder(
                proprio_dim=proprio_dim, augment=augment, channels=channels,
                feature_dim=feature_dim, precision=precision,
            )  # fmt: skip
        self.mlp = make_mlp(
            self.encoder.out_dim, 1, hidden_dims=tuple(hidden_dims), layer_norm=True
        )

    @torch.no_grad()
    def set_normalization(self, stats: dict[str, tuple[Tensor, Tensor]]) -> None:
        """Sets the standardisation: key -> (mean, std) over the training rows."""
        for key, (mean, std) in stats.items():
            getattr(self, f"{key}_mean").copy_(mean)
            getattr(self, f"{key}_std").copy_(std.clamp_min(1e-6))

    def forward(self, *inputs: Tensor) -> Tensor:
        """Maps the inputs of :func:`input_keys`, leading shape ``batch``, to ``(*batch, 1)``."""
        *rest, proprio = inputs
        proprio = (proprio - self.proprio_mean) / self.proprio_std
        if self.obs == "features":
            (features,) = rest
            features = (features - self.features_mean) / self.features_std
            return self.mlp(self.encoder(features, proprio))
        return self.mlp(self.encoder(*rest, proprio))
