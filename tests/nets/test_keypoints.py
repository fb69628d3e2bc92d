"""The keypoint encoder: its points are image positions, and reconstruction teaches it to
find a moving object without labels."""

from __future__ import annotations

import pytest
import torch

from srl.jobs.encoder import reconstruction_loss
from srl.nets.keypoints import KeypointDecoder, KeypointEncoder, SpatialSoftmax, grayscale_target


def test_spatial_softmax_gives_the_position_of_each_channels_peak():
    maps = torch.full((2, 3, 9, 9), -1e4)
    maps[0, 0, 0, 0] = maps[0, 1, 4, 8] = maps[0, 2, 8, 4] = 0.0  # (row, col)
    maps[1, :, 2, 6] = 0.0
    points = SpatialSoftmax()(maps)
    assert points.shape == (2, 3, 2)
    expected = [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]]  # (x, y): x from the column
    torch.testing.assert_close(points[0], torch.tensor(expected))
    torch.testing.assert_close(points[1], torch.tensor([[0.5, -0.5]] * 3))


def test_the_encoder_checks_its_images_and_keeps_the_batch_shape():
    enc = KeypointEncoder(channels=4, num_layers=2, keypoints=3)
    image = torch.zeros(2, 5, 64, 64, 3, dtype=torch.uint8)
    assert enc.points(image, image).shape == (2, 5, 2, 3, 2)
    assert enc.image_features(image, image).shape == (2, 5, 12) and enc.image_dim == 12
    with pytest.raises(ValueError, match="uint8 HWC"):
        enc.image_features(image.float(), image.float())
    with pytest.raises(ValueError, match="expects 2 images"):
        enc.image_features(image)
    assert KeypointEncoder(**enc.settings()).settings() == enc.settings()


def test_grayscale_target_averages_channels_and_pools():
    images = torch.zeros(1, 4, 4, 3, dtype=torch.uint8)
    images[0, :2, :2] = 255  # the top-left quarter white
    torch.testing.assert_close(grayscale_target(images, 2), torch.tensor([[1.0, 0, 0, 0]]))


SIZE = 32
#: The scene's fixed clutter: a random pixel's grey in [0, 170), drawn once.
BACKGROUND = torch.randint(0, 170, (SIZE, SIZE, 1), generator=torch.Generator().manual_seed(7))


def _squares(n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` frames of the clutter with a white 4x4 square at a random place, and its centre."""
    images = BACKGROUND.expand(SIZE, SIZE, 3).to(torch.uint8).repeat(n, 1, 1, 1)
    corners = torch.randint(0, SIZE - 4, (n, 2), generator=generator)
    for image, (row, col) in zip(images, corners.tolist(), strict=True):
        image[row : row + 4, col : col + 4] = 255
    return images, corners.float() + 2.0


def _centre_r2(enc: KeypointEncoder) -> float:
    """How much of the square's centre a linear read-out of the points explains, on
    frames apart from those it is fitted on."""
    images, centres = _squares(256, torch.Generator().manual_seed(1))
    with torch.no_grad():
        x = torch.cat([enc.image_features(images), torch.ones(256, 1)], dim=1)
    fit, test = slice(0, 192), slice(192, None)
    w = torch.linalg.lstsq(x[fit], centres[fit]).solution
    residual = centres[test] - x[test] @ w
    return float(1 - residual.pow(2).sum() / (centres[test] - centres[test].mean(0)).pow(2).sum())


def test_reconstruction_teaches_the_points_where_the_object_is():
    """No label, only the frames: before training the points follow the clutter (a random
    trunk's peaks), after it they locate the moving square."""
    torch.manual_seed(0)
    data = torch.Generator().manual_seed(0)
    enc = KeypointEncoder(num_cameras=1, image_size=SIZE, channels=8, num_layers=2, keypoints=4)
    dec = KeypointDecoder(num_cameras=1, keypoints=4, size=16)
    optim = torch.optim.Adam([*enc.parameters(), *dec.parameters()], lr=1e-3)
    before = _centre_r2(enc)
    for _ in range(200):
        images, _ = _squares(32, data)
        loss = reconstruction_loss(enc, dec, [images], 16)
        optim.zero_grad()
        loss.backward()
        optim.step()
    after = _centre_r2(enc)
    assert after > 0.65 and after > before + 0.15, (before, after)  # 0.50 -> 0.74 when written
