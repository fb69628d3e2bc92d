"""The frozen pixel encoder of ``obs.policy=embedding``: a learned reward net's conv trunk
or an srl-encoder run's encoder (label-free keypoints, or the state-regression encoder), and
the dataset's cache of its embeddings, computed when it is missing.

:func:`frozen_encoder` loads an ``srl-reward`` run's ``reward_model.pt`` or an
``srl-encoder`` run's ``encoder.pt`` (weights only) as an :class:`ImageEmbedding`;
:func:`embedding_cache` finds, checks or computes the cache of a dataset under it
(:mod:`srl.data.embeddings`). The env side runs the same module in
:class:`srl.envs.FrozenEmbedding`.
"""

from __future__ import annotations

import functools
import logging
import pickle
from pathlib import Path

import torch
from torch import Tensor, nn

from srl.data import TrajectoryDataset
from srl.data.embeddings import (
    EmbeddingCacheError,
    cache_dir,
    module_hash,
    open_embeddings,
    write_embeddings,
)
from srl.jobs.encoder import ENCODER_FILE, EncoderRunError, load_encoder
from srl.jobs.paths import writable_problem
from srl.nets import PixelEncoder
from srl.nets.keypoints import KeypointEncoder
from srl.rewards.models import MeanReward, NetReward, RewardModel, load_reward_model

__all__ = ["REWARD_MODEL", "ImageEmbedding", "embedding_cache", "encoder_hash", "frozen_encoder"]

log = logging.getLogger(__name__)

#: The file of an srl-reward run that holds its model.
REWARD_MODEL = "reward_model.pt"


class ImageEmbedding(nn.Module):
    """The image features of one or more pixel encoders, frozen.

    Each encoder maps both cameras to its ``image_dim`` image features: a
    :class:`~srl.nets.PixelEncoder`'s conv trunk and projection (its proprio half is
    dropped: the policy reads ``proprio`` itself), or a
    :class:`~srl.nets.keypoints.KeypointEncoder`'s feature points. Several encoders'
    features are concatenated (TGR-i's two co-trained nets). Always in eval mode (no
    random shifts), under ``torch.no_grad``.

    Args:
        encoders: the pixel encoders, in order.

    Attributes:
        out_dim: the embedding's size, the sum of the encoders' image-feature sizes.

    Examples:
        >>> embed = ImageEmbedding([PixelEncoder(channels=4, num_layers=1, feature_dim=6)])
        >>> image = torch.zeros(3, 64, 64, 3, dtype=torch.uint8)
        >>> embed(image, image).shape
        torch.Size([3, 6])
    """

    def __init__(self, encoders: list[PixelEncoder | KeypointEncoder]) -> None:
        super().__init__()
        if not encoders:
            raise ValueError("ImageEmbedding needs at least one PixelEncoder.")
        self.encoders = nn.ModuleList(encoders)
        self.out_dim = sum(e.image_dim for e in encoders)
        self.requires_grad_(False)
        self.eval()

    def train(self, mode: bool = True) -> ImageEmbedding:
        """Stays in eval mode: a frozen encoder never augments."""
        return super().train(False)

    @torch.no_grad()
    def forward(self, *images: Tensor) -> Tensor:
        """Maps the cameras, uint8 ``(*batch, H, W, 3)`` each, to ``(*batch, out_dim)``."""
        return torch.cat([e.image_features(*images) for e in self.encoders], dim=-1)


def _pixel_encoders(model: RewardModel, path: Path) -> list[PixelEncoder]:
    if isinstance(model, MeanReward):
        return [e for member in model.members for e in _pixel_encoders(member, path)]
    if isinstance(model, NetReward) and isinstance(model.head.encoder, PixelEncoder):
        return [model.head.encoder]
    reads = getattr(model, "obs", None) or ", ".join(map(str, model.in_keys))
    raise ValueError(
        f"obs.encoder={path}: a {model.kind!r} reward model reading {reads}, which has no "
        "pixel encoder; give the reward_model.pt of an srl-reward run with obs.reward=pixels."
    )


def _model_file(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        path = path / (REWARD_MODEL if (path / REWARD_MODEL).is_file() else ENCODER_FILE)
    if not path.is_file():
        raise FileNotFoundError(
            f"obs.encoder={path}: no such file; give an srl-reward run's {REWARD_MODEL} "
            f"(obs.reward=pixels), an srl-encoder run's {ENCODER_FILE}, or the folder that "
            "holds it."
        )
    return path


@functools.lru_cache(maxsize=4)
def _load(path: Path, stamp: tuple[int, int]) -> ImageEmbedding:
    if path.name == ENCODER_FILE:
        try:
            return ImageEmbedding([load_encoder(path)])
        except EncoderRunError as error:
            raise ValueError(f"obs.encoder={error}") from None
    try:
        model = load_reward_model(path)
    except pickle.UnpicklingError as error:
        raise ValueError(
            f"obs.encoder={path}: refused, it holds more than tensors and plain settings "
            f"(torch.load(weights_only=True): {str(error).splitlines()[0]}); only an "
            f"srl-reward run's {REWARD_MODEL} or an srl-encoder run's {ENCODER_FILE} is loaded."
        ) from None
    except (RuntimeError, KeyError, TypeError, ValueError) as error:
        raise ValueError(
            f"obs.encoder={path}: not an srl reward model ({error}); give an srl-reward "
            f"run's {REWARD_MODEL} or an srl-encoder run's {ENCODER_FILE}."
        ) from None
    return ImageEmbedding(_pixel_encoders(model, path))


def frozen_encoder(path: str | Path) -> ImageEmbedding:
    """The frozen image encoder of an srl-reward run's model or of an srl-encoder run:
    ``path`` is its ``reward_model.pt`` or ``encoder.pt`` (or the folder holding it),
    loaded with ``torch.load(weights_only=True)``; the file is read once per process
    while unchanged.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a file that holds pickled objects, that is no srl reward model or
            keypoint encoder, or a reward model without a pixel encoder
            (``obs.reward=features``), naming it.

    Examples:
        From an srl-reward run on pixels, or from srl-encoder::

            encoder = frozen_encoder("runs/srl-reward/<run>/reward=gt,supervision=episode,budget=1")
            encoder = frozen_encoder("runs/srl-encoder/lift")  # its encoder.pt
            encoder(front, hand).shape  # (*batch, encoder.out_dim)
    """
    path = _model_file(path).resolve()
    stat = path.stat()
    return _load(path, (stat.st_mtime_ns, stat.st_size))


def encoder_hash(path: str | Path) -> str:
    """The weights hash of the frozen encoder at ``path`` (:func:`frozen_encoder`,
    :func:`~srl.data.embeddings.module_hash`): the hash its caches are filed under, and what
    a stage key or a run's record holds so that another encoder is another run.

    Raises:
        FileNotFoundError, ValueError: as :func:`frozen_encoder`.
    """
    return module_hash(frozen_encoder(path))


def embedding_cache(
    dataset: str | Path | TrajectoryDataset,
    encoder: str | Path,
    *,
    batch_size: int = 256,
    device: str | torch.device = "cpu",
    verify: bool = True,
) -> tuple[Path, str]:
    """The cache of ``dataset``'s embeddings under the encoder at ``encoder``: checked and
    reused when it exists, computed (and logged) when it does not.

    Args:
        dataset: a pixel (or ``both``) dataset, or its folder.
        encoder: an srl-reward run's ``reward_model.pt`` or an srl-encoder run's ``encoder.pt``
            (:func:`frozen_encoder`).
        batch_size: rows per forward pass when computing.
        device: where the encoder runs when computing.
        verify: check the dataset's and the cache's files against their sha256.

    Returns:
        ``(cache folder, the encoder's weights hash)``: what
        :class:`~srl.data.embeddings.EmbeddedDataset` opens.

    Raises:
        EmbeddingCacheError: a cache there that another dataset or encoder made, or that
            is damaged, naming the file and how to compute it again; a folder that cannot
            be written.

    Examples:
        Once per (dataset, reward run); the second call only checks::

            cache, encoder_hash = embedding_cache("data/lift-pixels", "runs/.../reward_model.pt")
            ds = EmbeddedDataset("data/lift-pixels", cache, encoder_hash=encoder_hash)
    """
    if not isinstance(dataset, TrajectoryDataset):
        dataset = TrajectoryDataset(dataset, check_values=False, verify=verify)
    module = frozen_encoder(encoder)
    weights_hash = module_hash(module)
    dest = cache_dir(dataset.root, weights_hash)
    if dest.exists():
        open_embeddings(dest, dataset, encoder_hash=weights_hash, verify=verify)
        log.info("embeddings of %s: reusing %s", dataset.root, dest)
        return dest, weights_hash
    problem = writable_problem(dest.parent)
    if problem is not None:
        raise EmbeddingCacheError(
            f"the embeddings of {dataset.root} go to {dest}, but {problem}; make the dataset's "
            "folder writable, or copy the dataset where it can be."
        )
    log.info("embeddings of %s under %s: computing them once, into %s", dataset.root,
             _model_file(encoder), dest)  # fmt: skip
    module.to(device)
    try:
        write_embeddings(
            dataset, module, dest, encoder_hash=weights_hash,
            encoder_source=str(_model_file(encoder)), batch_size=batch_size,
        )  # fmt: skip
    finally:
        module.to("cpu")
    return dest, weights_hash
