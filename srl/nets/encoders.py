"""Observation encoders shared by the actor and the critic (and the reward nets).

``PixelEncoder`` reads the two uint8 HWC cameras and ``proprio``; ``FeatureEncoder``
reads ``features``, ``proprio`` and optionally ``hand_frame`` (written by
:class:`srl.envs.transforms.HandFrame`). Both map any leading batch shape to one vector.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn

from srl.envs.layout import (
    FEATURES_KEY,
    HAND_FRAME_KEY,
    IMAGE_SIZE,
    PIXEL_KEYS,
    PROPRIO_DIM,
    PROPRIO_KEY,
)
from srl.nets.mlp import make_mlp
from srl.nets.precision import Precision, PrecisionMLP, autocast, check_precision

#: Where the encoders write, and the actor and critic read.
EMBEDDING_KEY = "embedding"

EncoderObs = Literal["pixels", "features"]
ENCODER_OBS = ("pixels", "features")
#: An encoder's arithmetic (:mod:`srl.nets.precision`; the name the reward config reads).
ConvPrecision = Precision


class RandomShift(nn.Module):
    """DrQ's random-shift augmentation (Kostrikov et al. 2020, Sec. 3.1).

    Pads each image by ``pad`` pixels, repeating the border, and crops it back to its
    size at an offset drawn uniformly per image in ``[0, 2 * pad]²``. Identity in eval
    mode, so evaluation and acting never see shifted images.

    Args:
        pad: border width in pixels (DrQ: 4 for 84×84; we keep 4 at 64×64).

    Examples:
        >>> shift = RandomShift(pad=4).eval()
        >>> x = torch.rand(2, 3, 8, 8)
        >>> torch.equal(shift(x), x)
        True
    """

    def __init__(self, pad: int = 4) -> None:
        super().__init__()
        if pad < 0:
            raise ValueError(f"pad must be >= 0, got {pad}.")
        self.pad = pad

    def forward(self, images: Tensor) -> Tensor:
        """Shifts an ``(N, C, H, W)`` batch of any dtype and strides; returns the same shape.

        The crop reads the unpadded images at clamped indices, which is what cropping a
        replicate-padded copy reads, without building that copy: the encoder shifts its
        uint8 frames before the float conversion, a quarter of the bytes.
        """
        if not self.training or self.pad == 0:
            return images
        n, _, height, width = images.shape
        device = images.device
        offsets = torch.randint(-self.pad, self.pad + 1, (n, 2), device=device)
        rows = (torch.arange(height, device=device) + offsets[:, :1]).clamp_(0, height - 1)
        cols = (torch.arange(width, device=device) + offsets[:, 1:]).clamp_(0, width - 1)
        batch = torch.arange(n, device=device)[:, None, None]
        # Advanced indices around a slice put their dims first: (N, H, W, C).
        crops = images[batch, :, rows[:, :, None], cols[:, None, :]]
        return crops.permute(0, 3, 1, 2)  # (N, H, W, C) -> (N, C, H, W)


def check_images(
    owner: str, images: Sequence[Tensor], num_cameras: int, size: int, what: str = "images"
) -> None:
    """Raises a ``ValueError`` naming ``owner`` unless ``images`` are ``num_cameras`` uint8
    HWC ``(..., size, size, 3)`` tensors, the cameras as stored."""
    if len(images) != num_cameras:
        raise ValueError(f"{owner} expects {num_cameras} {what}, got {len(images)} images.")
    for image in images:
        if image.dtype != torch.uint8 or tuple(image.shape[-3:]) != (size, size, 3):
            raise ValueError(
                f"{owner} expects uint8 HWC images of shape (..., {size}, {size}, 3), "
                f"got {image.dtype} {tuple(image.shape)}."
            )


class PixelEncoder(nn.Module):
    """Camera images and proprioception to one feature vector.

    Each camera goes through the same conv trunk (DrQ/SAC-AE's small encoder: a 3×3
    stride-2 conv, then stride-1 3×3 convs, ``channels`` wide, ReLU); the flattened
    maps of all cameras are projected to ``feature_dim`` with LayerNorm and tanh, and
    concatenated with an MLP embedding of ``proprio``. Images arrive as stored: uint8,
    HWC; they are scaled to ``[0, 1]`` and moved to CHW here.

    Args:
        num_cameras: how many images ``forward`` receives before ``proprio``.
        image_size: height and width of each image.
        channels: conv width.
        num_layers: number of conv layers (the first has stride 2).
        feature_dim: size of the projected image features.
        proprio_dim: size of ``proprio``.
        proprio_embed_dim: size of the proprio embedding.
        augment: apply :class:`RandomShift` in training mode.
        pad: the shift's padding.
        precision: ``"bf16"`` runs the encoder (conv trunk, projection, proprio MLP) in
            bfloat16 autocast, its output float32 (:mod:`srl.nets.precision`; on this
            machine's AMX CPU the trunk ran 2.7-3x the fp32 one, docs/results/speed.md).
            ``"fp32"`` (default) leaves any autocast of the caller's in force.

    Attributes:
        out_dim: ``feature_dim + proprio_embed_dim``.
        image_dim: ``feature_dim``, the size of :meth:`image_features`.

    Examples:
        >>> enc = PixelEncoder()
        >>> front = torch.zeros(5, 64, 64, 3, dtype=torch.uint8)
        >>> enc(front, front.clone(), torch.zeros(5, 36)).shape
        torch.Size([5, 114])
    """

    def __init__(
        self,
        *,
        num_cameras: int = len(PIXEL_KEYS),
        image_size: int = IMAGE_SIZE,
        channels: int = 32,
        num_layers: int = 4,
        feature_dim: int = 50,
        proprio_dim: int = PROPRIO_DIM,
        proprio_embed_dim: int = 64,
        augment: bool = True,
        pad: int = 4,
        precision: ConvPrecision = "fp32",
    ) -> None:
        super().__init__()
        if num_layers < 1:
            raise ValueError(f"num_layers must be >= 1, got {num_layers}.")
        self.precision = check_precision(precision)
        self.num_cameras = num_cameras
        self.image_size = image_size
        self.proprio_dim = proprio_dim
        self.shift = RandomShift(pad) if augment else nn.Identity()
        # In-place ReLUs: a conv's backward reads its input, not its output, so the
        # activations need no second copy (a tenth of a pixel update's time, profiled).
        layers: list[nn.Module] = [nn.Conv2d(3, channels, 3, stride=2), nn.ReLU(inplace=True)]
        for _ in range(num_layers - 1):
            layers += [nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(inplace=True)]
        self.trunk = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            flat = self.trunk(torch.zeros(1, 3, image_size, image_size)).shape[-1]
        self.projection = PrecisionMLP(
            nn.Linear(num_cameras * flat, feature_dim), nn.LayerNorm(feature_dim), nn.Tanh(),
            precision=precision,
        )  # fmt: skip
        self.proprio_mlp = make_mlp(
            proprio_dim, proprio_embed_dim, hidden_dims=(proprio_embed_dim,), layer_norm=True,
            precision=precision,
        )  # fmt: skip
        self.proprio_embed_dim = proprio_embed_dim
        self.image_dim = feature_dim
        self.out_dim = feature_dim + proprio_embed_dim

    def _check(self, images: Sequence[Tensor], proprio: Tensor) -> None:
        check_images(
            "PixelEncoder", images, self.num_cameras, self.image_size, "images then proprio"
        )
        if proprio.shape[-1] != self.proprio_dim:
            raise ValueError(
                f"PixelEncoder expects proprio of shape (..., {self.proprio_dim}), "
                f"got {tuple(proprio.shape)}."
            )

    def image_features(self, *images: Tensor) -> Tensor:
        """The image half of :meth:`forward`: the cameras, uint8 ``(*batch, H, W, 3)``
        each, through the (shifted, in training mode) trunk and the projection, to
        ``(*batch, feature_dim)``; no proprio."""
        batch = images[0].shape[:-3]
        size = self.image_size
        stacked = torch.stack(images, dim=len(batch))  # (*batch, K, H, W, 3)
        x = stacked.reshape(-1, size, size, 3)  # (*batch, K, H, W, 3) -> (N*K, H, W, 3)
        x = self.shift(x.permute(0, 3, 1, 2))  # (N*K, H, W, 3) -> (N*K, 3, H, W), uint8
        with autocast(self.precision, x.device.type):
            maps = self.trunk(x.float().div_(255.0))  # (N*K, flat), bf16 under autocast
        return self.projection(maps.reshape(*batch, -1))  # (*batch, K*flat) -> (*batch, F)

    def forward(self, *inputs: Tensor) -> Tensor:
        """Encodes ``(*images, proprio)``, each with leading shape ``batch``.

        Returns:
            ``(*batch, out_dim)`` features: :meth:`image_features`, then the proprio MLP's.
        """
        *images, proprio = inputs
        self._check(images, proprio)
        return torch.cat([self.image_features(*images), self.proprio_mlp(proprio)], dim=-1)


class FeatureEncoder(nn.Module):
    """Object features and proprioception to one vector: their concatenation, or an MLP of it.

    ``forward`` takes ``features``, ``proprio`` and then one vector per ``extra_dims``
    entry (``hand_frame``, from :class:`srl.envs.transforms.HandFrame`, for the agents).
    The concatenation is standardised first, ``(x - loc) / scale``, with buffers that
    start as the identity (0 and 1) and are set from data by :meth:`set_normalization`;
    being buffers, they travel with the state_dict and the checkpoint. Raw Jaco features
    mix metres, quaternions and velocities, so standardising them matters to every
    learner on this data (docs/results/learnability.md standardises too).

    Args:
        features_dim: size of ``features``.
        proprio_dim: size of ``proprio``.
        extra_dims: sizes of the vectors after ``proprio``.
        embed_dim: output size of the MLP; ``None`` skips the MLP (identity on the
            concatenation).
        hidden_dims: the MLP's hidden widths.
        layer_norm: LayerNorm in the MLP.
        precision: the MLP's arithmetic (:mod:`srl.nets.precision`); the standardisation
            stays float32.

    Attributes:
        in_dims: the sizes of the vectors ``forward`` takes, in order.
        in_dim: size of the (standardised) input vector :meth:`inputs` builds.
        out_dim: ``embed_dim``, or ``in_dim`` without an MLP.

    Examples:
        >>> enc = FeatureEncoder(7, embed_dim=None)
        >>> enc(torch.ones(2, 7), torch.zeros(2, 36)).shape
        torch.Size([2, 43])
        >>> enc.set_normalization(torch.ones(43), 2 * torch.ones(43))
        >>> enc(torch.ones(2, 7), torch.ones(2, 36)).abs().max().item()
        0.0
    """

    def __init__(
        self,
        features_dim: int,
        proprio_dim: int = PROPRIO_DIM,
        *,
        extra_dims: Sequence[int] = (),
        embed_dim: int | None = 256,
        hidden_dims: Sequence[int] = (256,),
        layer_norm: bool = True,
        precision: Precision = "fp32",
    ) -> None:
        super().__init__()
        check_precision(precision)
        self.in_dims = (features_dim, proprio_dim, *extra_dims)
        if any(dim < 1 for dim in self.in_dims):
            raise ValueError(f"FeatureEncoder's input sizes must be >= 1, got {self.in_dims}.")
        self.in_dim = in_dim = sum(self.in_dims)
        self.register_buffer("loc", torch.zeros(in_dim))
        self.register_buffer("scale", torch.ones(in_dim))
        if embed_dim is None:
            self.mlp: nn.Module = nn.Identity()
            self.out_dim = in_dim
        else:
            self.mlp = make_mlp(
                in_dim,
                embed_dim,
                hidden_dims=hidden_dims,
                layer_norm=layer_norm,
                output_activation=nn.ReLU,
                precision=precision,
            )
            self.out_dim = embed_dim

    @torch.no_grad()
    def set_normalization(self, loc: Tensor, scale: Tensor, *, min_scale: float = 1e-3) -> None:
        """Sets the standardisation of :meth:`inputs`; ``scale`` is floored at
        ``min_scale`` so that constant inputs (a fixed goal) do not blow up."""
        size = self.in_dim
        if loc.shape != (size,) or scale.shape != (size,):
            raise ValueError(
                f"loc and scale must have shape ({size},), got {tuple(loc.shape)} and "
                f"{tuple(scale.shape)}."
            )
        self.loc.copy_(loc)
        self.scale.copy_(scale.clamp(min=min_scale))

    def inputs(self, *vectors: Tensor) -> Tensor:
        """The raw input vector, ``(*batch, in_dim)``: the concatenation of ``vectors``,
        after checking their sizes. Standardisation statistics are taken over this."""
        sizes = tuple(vector.shape[-1] for vector in vectors)
        if sizes != self.in_dims:
            raise ValueError(
                f"FeatureEncoder expects vectors of sizes {self.in_dims} (features, proprio, "
                f"then the extra ones), got {[tuple(v.shape) for v in vectors]}."
            )
        return torch.cat(vectors, dim=-1)

    def forward(self, *vectors: Tensor) -> Tensor:
        """Maps ``features``, ``proprio`` and the extra vectors, each ``(*batch, size)``,
        to ``(*batch, out_dim)``."""
        return self.mlp((self.inputs(*vectors) - self.loc) / self.scale)


def make_encoder(
    obs: EncoderObs,
    *,
    features_dim: int | None = None,
    hand_frame_dim: int = 0,
    out_key: str = EMBEDDING_KEY,
    **kwargs,
) -> TensorDictModule:
    """Wraps :class:`PixelEncoder` or :class:`FeatureEncoder` to read and write srl's keys.

    Args:
        obs: ``"pixels"`` reads ``pixels_front``, ``pixels_hand`` and ``proprio``;
            ``"features"`` reads ``features``, ``proprio`` and, with ``hand_frame_dim``,
            ``hand_frame``.
        features_dim: size of ``features`` (required for ``obs="features"``).
        hand_frame_dim: size of ``hand_frame`` (:func:`srl.envs.hand_frame_dim`); 0 reads
            none. The env and the batches must carry it (:class:`srl.envs.HandFrame`).
        out_key: where the embedding is written.
        **kwargs: passed to the encoder class.

    Returns:
        A :class:`~tensordict.nn.TensorDictModule`; the encoder itself is its ``.module``
        (with ``out_dim``).

    Examples:
        >>> from tensordict import TensorDict
        >>> enc = make_encoder("features", features_dim=7, embed_dim=16)
        >>> td = TensorDict(features=torch.zeros(3, 7), proprio=torch.zeros(3, 36), batch_size=[3])
        >>> enc(td)["embedding"].shape
        torch.Size([3, 16])
    """
    if obs == "pixels":
        return TensorDictModule(
            PixelEncoder(**kwargs), in_keys=[*PIXEL_KEYS, PROPRIO_KEY], out_keys=[out_key]
        )
    if obs == "features":
        if features_dim is None:
            raise ValueError('make_encoder("features") needs features_dim.')
        extra = {HAND_FRAME_KEY: hand_frame_dim} if hand_frame_dim else {}
        return TensorDictModule(
            FeatureEncoder(features_dim, extra_dims=tuple(extra.values()), **kwargs),
            in_keys=[FEATURES_KEY, PROPRIO_KEY, *extra],
            out_keys=[out_key],
        )
    raise ValueError(f"obs={obs!r} is not allowed; choose one of: {', '.join(ENCODER_OBS)}.")
