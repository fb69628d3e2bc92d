"""A frozen encoder's embeddings of a dataset's cameras, computed once and cached beside it.

A cache is a folder of its own, ``<dataset's parent>/embeddings/<dataset name>-<encoder id>``
(:func:`cache_dir`), in the dataset's layout (:mod:`srl.data.schema`)::

    embeddings.json      format, the dataset's content hash, the encoder's weights hash,
                         the embedding size, the row counts, each file's size and sha256
    steps/pixel_embedding.memmap    one float32 row per step: the step's observation
    final/pixel_embedding.memmap    one per episode: its last next-observation

:class:`EmbeddedDataset` opens a dataset with its cache: batches carry ``pixel_embedding``
for s and s' (rebuilt as the dataset rebuilds next observations) instead of the cameras.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from srl.data.dataset import TrajectoryDataset
from srl.data.schema import KeySpec, key_file
from srl.data.storage import (
    DatasetError,
    TrajectoryStorage,
    file_record,
    load_part,
    verify_files,
)
from srl.data.writer import PartWriter
from srl.envs.layout import PIXEL_EMBEDDING_KEY, PIXEL_KEYS

__all__ = [
    "EMBEDDINGS_MANIFEST",
    "EmbeddedDataset",
    "EmbeddingCacheError",
    "cache_dir",
    "module_hash",
    "open_embeddings",
    "write_embeddings",
]

log = logging.getLogger(__name__)

FORMAT = "srl.embeddings/1"
EMBEDDINGS_MANIFEST = "embeddings.json"
CACHE_PARTS = ("steps", "final")
#: What to do about a cache that cannot be used: it is derived data, so compute it again.
RECOMPUTE = (
    "delete {dest} and compute it again: srl-train computes a missing cache (or call "
    "srl.jobs.embeddings.embedding_cache(dataset, encoder))"
)


class EmbeddingCacheError(DatasetError):
    """An embedding cache that is missing, damaged, or made from another dataset or encoder."""


def module_hash(module: nn.Module) -> str:
    """sha256 over ``module``'s state dict: every tensor's name, dtype, shape and bytes, in
    name order. Two encoders with the same hash compute the same embeddings.

    Examples:
        >>> a, b = nn.Linear(2, 2), nn.Linear(2, 2)
        >>> module_hash(a) == module_hash(a), module_hash(a) == module_hash(b)
        (True, False)
    """
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        tensor = tensor.detach().cpu().contiguous()
        digest.update(f"{name}:{tensor.dtype}:{list(tensor.shape)}".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())  # 0-d too
    return digest.hexdigest()


def cache_dir(dataset: str | Path, encoder_hash: str) -> Path:
    """Where the cache of ``dataset`` under the encoder of ``encoder_hash`` lives:
    ``<dataset's parent>/embeddings/<dataset name>-<first 12 hex digits of the hash>``.

    Examples:
        >>> cache_dir("data/lift-pixels", "0123456789abcdef" * 4).as_posix()
        'data/embeddings/lift-pixels-0123456789ab'
    """
    dataset = Path(dataset)
    return dataset.parent / "embeddings" / f"{dataset.name}-{encoder_hash[:12]}"


def _is_ours(folder: Path) -> bool:
    """``folder`` holds a cache (or the partial folder of one) and nothing else."""
    if not folder.is_dir() or folder.is_symlink():
        return False
    return all(entry.name in (EMBEDDINGS_MANIFEST, *CACHE_PARTS) for entry in folder.iterdir())


def _device_of(encoder: nn.Module) -> torch.device:
    parameter = next(encoder.parameters(), None)
    return parameter.device if parameter is not None else torch.device("cpu")


@torch.no_grad()
def _embed_part(encoder: nn.Module, part: TensorDictBase, writer: PartWriter, batch: int) -> int:
    """Appends ``encoder``'s embeddings of ``part``'s cameras, ``batch`` rows at a time."""
    device = _device_of(encoder)
    rows = part.shape[0]
    dim = 0
    for start in range(0, rows, batch):
        images = [part.get(key)[start : start + batch].to(device) for key in PIXEL_KEYS]
        embedding = encoder(*images).float().cpu()  # (b, dim)
        dim = embedding.shape[-1]
        writer.append(TensorDict({PIXEL_EMBEDDING_KEY: embedding}, batch_size=[len(embedding)]))
    return dim


def write_embeddings(
    dataset: TrajectoryDataset,
    encoder: nn.Module,
    dest: str | Path,
    *,
    encoder_hash: str | None = None,
    encoder_source: str = "",
    batch_size: int = 256,
    replace: bool = False,
) -> Path:
    """Computes ``encoder``'s embedding of every step's observation and every episode's
    final observation of ``dataset``, and writes them to ``dest`` (atomically: into
    ``<dest>.partial``, its manifest last, then renamed).

    The encoder runs in eval mode under ``torch.no_grad``, ``batch_size`` rows at a time;
    it takes the cameras (:data:`~srl.envs.layout.PIXEL_KEYS`, uint8 HWC) and returns
    ``(rows, dim)``.

    Args:
        dataset: an opened pixel (or ``both``) dataset.
        encoder: the frozen encoder (the same module that the env's
            :class:`~srl.envs.FrozenEmbedding` runs).
        dest: the cache folder (:func:`cache_dir`).
        encoder_hash: :func:`module_hash` of ``encoder`` (computed when ``None``).
        encoder_source: where the encoder came from, recorded in the manifest.
        batch_size: rows per forward pass.
        replace: replace an existing cache at ``dest`` (only a folder holding a cache
            and nothing else; anything else there is refused).

    Returns:
        ``dest``.

    Raises:
        EmbeddingCacheError: ``dest`` (or ``<dest>.partial``) holds something that is not
            a cache, or a cache while ``replace`` is false; or ``dataset`` has no cameras.
    """
    dest = Path(dest)
    missing = [key for key in PIXEL_KEYS if key not in dataset.manifest.keys["steps"]]
    if missing:
        raise EmbeddingCacheError(
            f"{dataset.root} stores no {', '.join(missing)} (obs={dataset.manifest.obs!r}); a "
            "pixel embedding needs a dataset made with obs=pixels or obs=both."
        )
    partial = Path(f"{dest}.partial")
    for folder in (dest, partial):
        if folder.exists() and not _is_ours(folder):
            raise EmbeddingCacheError(
                f"{folder}: exists and is not an embedding cache; it is left as it is. Move "
                "it away, or put the dataset elsewhere."
            )
    if dest.exists() and not replace:
        raise EmbeddingCacheError(f"{dest}: a cache is already there (replace=True to redo it).")
    encoder_hash = encoder_hash or module_hash(encoder)
    was_training = encoder.training
    encoder.eval()
    shutil.rmtree(partial, ignore_errors=True)  # an interrupted run's, checked above
    partial.mkdir(parents=True)
    parts = {"steps": dataset.storage.get(slice(None)), "final": dataset.storage.final}
    files, dims = {}, set()
    try:
        for name, part in parts.items():
            writer = PartWriter(partial, name)
            dims.add(_embed_part(encoder, part, writer, batch_size))
            writer.close()
            files[key_file(name, PIXEL_EMBEDDING_KEY)] = file_record(
                partial / key_file(name, PIXEL_EMBEDDING_KEY)
            )
    finally:
        encoder.train(was_training)
    (dim,) = dims - {0} or {0}
    manifest = {
        "format": FORMAT, "dataset": str(dataset.root),
        "dataset_hash": dataset.manifest.content_hash, "encoder": encoder_source,
        "encoder_hash": encoder_hash, "embedding_dim": dim,
        "rows": {"steps": len(parts["steps"]), "final": len(parts["final"])}, "files": files,
    }  # fmt: skip
    (partial / EMBEDDINGS_MANIFEST).write_text(json.dumps(manifest, indent=1))
    if dest.exists():
        shutil.rmtree(dest)
    os.replace(partial, dest)
    log.info("embeddings of %s (%d rows, size %d) written to %s", dataset.root,
             len(parts["steps"]), dim, dest)  # fmt: skip
    return dest


def _read_manifest(dest: Path) -> dict:
    path = dest / EMBEDDINGS_MANIFEST
    fix = RECOMPUTE.format(dest=dest)
    if not path.is_file():
        raise EmbeddingCacheError(f"{path}: no such file, so {dest} is no finished cache; {fix}.")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise EmbeddingCacheError(f"{path}: unreadable ({error}); {fix}.") from None
    fields = {"format": str, "dataset_hash": str, "encoder_hash": str, "embedding_dim": int,
              "rows": dict, "files": dict}  # fmt: skip
    bad = [k for k, kind in fields.items() if not isinstance(data, dict) or
           not isinstance(data.get(k), kind) or isinstance(data.get(k), bool)]  # fmt: skip
    if bad:
        raise EmbeddingCacheError(f"{path}: damaged (no valid {', '.join(bad)}); {fix}.")
    if data["format"] != FORMAT:
        raise EmbeddingCacheError(
            f"{path}: format {data['format']!r}, but this srl reads {FORMAT!r}; {fix}."
        )
    return data


def open_embeddings(
    dest: str | Path, dataset: TrajectoryDataset, *, encoder_hash: str, verify: bool = True
) -> tuple[TensorDictBase, TensorDictBase]:
    """The cache at ``dest`` as ``(steps, final)`` TensorDicts of ``pixel_embedding``,
    memory-mapped read-only, after checking that it was made from ``dataset`` (its
    content hash) with the encoder of ``encoder_hash``, and that its files are whole.

    Args:
        dest: the cache folder.
        dataset: the dataset the cache must belong to.
        encoder_hash: :func:`module_hash` of the encoder the cache must come from.
        verify: check each file's sha256 against the cache's manifest.

    Raises:
        EmbeddingCacheError: naming the file and what to do (compute the cache again) for a
            missing or damaged manifest, another dataset's or encoder's cache, row counts
            that are not the dataset's, or a missing, resized or corrupt file.
    """
    dest = Path(dest)
    data = _read_manifest(dest)
    path, fix = dest / EMBEDDINGS_MANIFEST, RECOMPUTE.format(dest=dest)
    if data["dataset_hash"] != dataset.manifest.content_hash:
        raise EmbeddingCacheError(
            f"{path}: made from another dataset than {dataset.root} (its content hash "
            f"{data['dataset_hash'][:12]}..., the dataset's {dataset.manifest.content_hash[:12]}"
            f"...): the dataset changed since; {fix}."
        )
    if data["encoder_hash"] != encoder_hash:
        raise EmbeddingCacheError(
            f"{path}: made with another encoder (weights hash {data['encoder_hash'][:12]}..., "
            f"this encoder's {encoder_hash[:12]}...); {fix}."
        )
    rows = {"steps": dataset.manifest.steps, "final": dataset.manifest.episodes}
    if data["rows"] != rows:
        raise EmbeddingCacheError(
            f"{path}: rows {data['rows']}, but {dataset.root} has {rows}; {fix}."
        )
    spec = {PIXEL_EMBEDDING_KEY: KeySpec("float32", (data["embedding_dim"],))}
    expected = {key_file(part, PIXEL_EMBEDDING_KEY) for part in CACHE_PARTS}
    if set(data["files"]) != expected:
        raise EmbeddingCacheError(f"{path}: files must list {sorted(expected)}; {fix}.")
    try:
        parts = [load_part(dest, part, spec, rows[part]) for part in CACHE_PARTS]
        if verify:
            verify_files(dest, data["files"])
    except DatasetError as error:
        raise EmbeddingCacheError(f"embedding cache {dest}: {error} Instead, {fix}.") from None
    return parts[0], parts[1]


class EmbeddedDataset(TrajectoryDataset):
    """A :class:`TrajectoryDataset` whose batches carry a frozen encoder's embedding of the
    cameras, from its cache, instead of the cameras.

    Every row holds ``pixel_embedding`` (and under ``"next"`` the next observation's, from
    the cache's ``final`` rows after an episode's last step, as the dataset rebuilds its
    next observations); ``pixels_front`` and ``pixels_hand`` are left out of the batches,
    so sampling costs what a features dataset's does.

    Args:
        path: the dataset.
        cache: its cache folder (:func:`write_embeddings`).
        encoder_hash: :func:`module_hash` of the encoder the cache must come from.
        **kwargs: :class:`TrajectoryDataset`'s (``verify`` checks the cache's files too).

    Raises:
        EmbeddingCacheError: the cache does not belong to this dataset and encoder, or is
            damaged (:func:`open_embeddings`).

    Examples:
        Given a pixel dataset and a cache of it (``srl.jobs.embeddings.embedding_cache``
        computes one)::

            ds = EmbeddedDataset("data/lift", cache, encoder_hash=module_hash(encoder))
            ds.sample(8)["next", "pixel_embedding"].shape  # (8, encoder.out_dim)
    """

    def __init__(self, path: str | Path, cache: str | Path, *, encoder_hash: str, **kwargs):
        self.cache, self.encoder_hash = Path(cache), encoder_hash
        self._verify_cache = kwargs.get("verify", True)
        super().__init__(path, **kwargs)

    def _make_storage(self, steps: TensorDictBase, final: TensorDictBase) -> TrajectoryStorage:
        embedded_steps, embedded_final = open_embeddings(
            self.cache, self, encoder_hash=self.encoder_hash, verify=self._verify_cache
        )
        self.embedding_dim = embedded_steps.get(PIXEL_EMBEDDING_KEY).shape[-1]
        steps = steps.exclude(*PIXEL_KEYS).update(embedded_steps)
        final = final.exclude(*PIXEL_KEYS).update(embedded_final)
        self.obs_keys = (
            *(key for key in self.obs_keys if key not in PIXEL_KEYS),
            PIXEL_EMBEDDING_KEY,
        )
        return TrajectoryStorage(steps, final, self.obs_keys, self.hidden_keys)
