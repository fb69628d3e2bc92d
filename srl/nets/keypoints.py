"""A label-free pixel encoder: the deep spatial autoencoder's feature points
(Finn et al. 2016), for the frozen-encoder policy input (``obs.policy=embedding``).

:class:`KeypointEncoder` maps each camera to ``keypoints`` image positions, the expected
``(x, y)`` of each channel of its last conv layer under a spatial softmax; the
:class:`KeypointDecoder` reconstructs a small grayscale copy of each camera from them, drawn
as Gaussian maps (Jakab et al. 2018), which is what trains the encoder (``srl-encoder``, :mod:`srl.jobs.encoder`). No reward, success
or state labels enter: only the frames.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from srl.envs.layout import IMAGE_SIZE, PIXEL_KEYS
from srl.nets.encoders import check_images

__all__ = [
    "KeypointDecoder",
    "KeypointEncoder",
    "SpatialSoftmax",
    "gaussian_maps",
    "grayscale_target",
]


class SpatialSoftmax(nn.Module):
    """Each channel's expected image position under a softmax over its pixels (Finn et al.
    2016, Sec. 4; Levine et al. 2016): ``(N, C, H, W)`` maps to ``(N, C, 2)`` points
    ``(x, y)`` in ``[-1, 1]``, with a learned temperature.

    Examples:
        >>> maps = torch.full((1, 1, 5, 5), -1e4)
        >>> maps[0, 0, 4, 0] = 0.0  # the bottom-left pixel
        >>> SpatialSoftmax()(maps).round(decimals=3).tolist()
        [[[-1.0, 1.0]]]
    """

    def __init__(self, temperature: float = 1.0) -> None:
        super().__init__()
        self.log_temperature = nn.Parameter(torch.tensor(float(temperature)).log())

    def forward(self, maps: Tensor) -> Tensor:
        n, c, h, w = maps.shape
        weights = F.softmax(maps.reshape(n, c, h * w) / self.log_temperature.exp(), dim=-1)
        ys, xs = torch.meshgrid(
            torch.linspace(-1.0, 1.0, h, device=maps.device, dtype=weights.dtype),
            torch.linspace(-1.0, 1.0, w, device=maps.device, dtype=weights.dtype),
            indexing="ij",
        )
        grid = torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=-1)  # (H*W, 2)
        return weights @ grid  # (N, C, H*W) @ (H*W, 2) -> (N, C, 2)


class KeypointEncoder(nn.Module):
    """The cameras to feature points: a conv trunk shared by the cameras (a 3×3 stride-2
    conv, then stride-1 3×3 convs, ReLU; the last has ``keypoints`` channels) and a
    :class:`SpatialSoftmax`. Images arrive as stored: uint8, HWC.

    Args:
        num_cameras: how many images :meth:`image_features` receives.
        image_size: height and width of each image.
        channels: the conv width before the last layer.
        num_layers: number of conv layers (the first has stride 2).
        keypoints: feature points per camera.

    Attributes:
        image_dim: the embedding's size, ``num_cameras * keypoints * 2``.

    Examples:
        >>> enc = KeypointEncoder(channels=8, num_layers=2, keypoints=4)
        >>> front = torch.zeros(5, 64, 64, 3, dtype=torch.uint8)
        >>> enc.image_features(front, front).shape
        torch.Size([5, 16])
    """

    def __init__(
        self,
        *,
        num_cameras: int = len(PIXEL_KEYS),
        image_size: int = IMAGE_SIZE,
        channels: int = 32,
        num_layers: int = 3,
        keypoints: int = 16,
    ) -> None:
        super().__init__()
        if num_layers < 1:
            raise ValueError(f"num_layers must be >= 1, got {num_layers}.")
        if keypoints < 1:
            raise ValueError(f"keypoints must be >= 1, got {keypoints}.")
        self.num_cameras, self.image_size, self.keypoints = num_cameras, image_size, keypoints
        self._settings = {
            "num_cameras": num_cameras, "image_size": image_size, "channels": channels,
            "num_layers": num_layers, "keypoints": keypoints,
        }  # fmt: skip
        widths = [3] + [channels] * (num_layers - 1) + [keypoints]
        layers: list[nn.Module] = []
        for i in range(num_layers):
            layers += [nn.Conv2d(widths[i], widths[i + 1], 3, stride=2 if i == 0 else 1)]
            if i < num_layers - 1:  # the last layer's maps are the softmax's logits
                layers += [nn.ReLU(inplace=True)]
        self.trunk = nn.Sequential(*layers)
        self.softmax = SpatialSoftmax()
        self.image_dim = num_cameras * keypoints * 2

    def points(self, *images: Tensor) -> Tensor:
        """The cameras, uint8 ``(*batch, H, W, 3)`` each, to ``(*batch, cameras, K, 2)``."""
        size = self.image_size
        check_images("KeypointEncoder", images, self.num_cameras, size)
        batch = images[0].shape[:-3]
        x = torch.stack(images, dim=len(batch)).reshape(-1, size, size, 3)  # (N*cams, H, W, 3)
        x = x.permute(0, 3, 1, 2).float().div_(255.0)  # -> (N*cams, 3, H, W)
        points = self.softmax(self.trunk(x))  # (N*cams, K, 2)
        return points.reshape(*batch, self.num_cameras, self.keypoints, 2)

    def image_features(self, *images: Tensor) -> Tensor:
        """:meth:`points` flattened: ``(*batch, image_dim)``, what the policy reads."""
        points = self.points(*images)
        return points.reshape(*points.shape[:-3], self.image_dim)

    def settings(self) -> dict:
        """The constructor's arguments (plain values: what ``encoder.pt`` stores)."""
        return dict(self._settings)


def grayscale_target(images: Tensor, size: int) -> Tensor:
    """What the decoder reconstructs: uint8 HWC ``(N, H, W, 3)`` images as grayscale in
    ``[0, 1]``, average-pooled to ``(N, size * size)`` (Finn et al. reconstruct a
    downsampled grayscale image too)."""
    gray = images.float().mean(dim=-1, keepdim=True).div_(255.0)  # (N, H, W, 1)
    pooled = F.adaptive_avg_pool2d(gray.permute(0, 3, 1, 2), size)  # (N, 1, size, size)
    return pooled.reshape(len(images), size * size)


def gaussian_maps(points: Tensor, size: int, sigma: float) -> Tensor:
    """``(N, K, 2)`` points ``(x, y)`` in ``[-1, 1]`` to ``(N, K, size, size)`` maps, each a
    Gaussian of width ``sigma`` (in the same units) at its point (Jakab et al. 2018, Eq. 2)."""
    axis = torch.linspace(-1.0, 1.0, size, device=points.device, dtype=points.dtype)
    dx = (axis - points[..., 0:1]).pow(2)  # (N, K, size): along x, the columns
    dy = (axis - points[..., 1:2]).pow(2)  # (N, K, size): along y, the rows
    return torch.exp(-(dy[..., :, None] + dx[..., None, :]) / (2 * sigma**2))


class KeypointDecoder(nn.Module):
    """Each camera's :func:`grayscale_target` from its feature points: the points drawn as
    Gaussian maps (:func:`gaussian_maps`), then a small conv net per camera. The maps can
    only say where things are, so the points must follow what moves (Jakab et al. 2018's
    bottleneck). Finn et al. 2016 decode the points with one linear layer; on the test's
    cluttered frames (tests/nets/test_keypoints.py) that did not move the points towards
    the object in 300 steps, where these maps did.

    Args:
        num_cameras: cameras, as the encoder's.
        keypoints: feature points per camera, as the encoder's.
        size: the reconstructed image's side.
        channels: the conv net's width.
        sigma: the maps' width, in the points' units (the image spans ``[-1, 1]``).

    Examples:
        >>> dec = KeypointDecoder(num_cameras=2, keypoints=4, size=8)
        >>> dec(torch.zeros(3, 2, 4, 2)).shape
        torch.Size([3, 2, 64])
    """

    def __init__(
        self,
        *,
        num_cameras: int,
        keypoints: int,
        size: int = 32,
        channels: int = 16,
        sigma: float = 0.1,
    ) -> None:
        super().__init__()
        self.size, self.sigma = size, sigma
        self.heads = nn.ModuleList(
            nn.Sequential(
                nn.Conv2d(keypoints, channels, 3, padding=1),
                nn.ReLU(inplace=True),
                nn.Conv2d(channels, channels, 3, padding=1),
                nn.ReLU(inplace=True),
                nn.Conv2d(channels, 1, 3, padding=1),
            )  # fmt: skip
            for _ in range(num_cameras)
        )

    def forward(self, points: Tensor) -> Tensor:
        """``(N, cameras, K, 2)`` points to ``(N, cameras, size * size)`` images."""
        n = points.shape[0]
        images = [
            head(gaussian_maps(points[:, i], self.size, self.sigma)).reshape(n, -1)
            for i, head in enumerate(self.heads)
        ]  # each (N, K, size, size) -> (N, 1, size, size) -> (N, size * size)
        return torch.stack(images, dim=1)
