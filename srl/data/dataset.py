"""``TrajectoryDataset``: a finalised dataset directory as a TorchRL replay buffer.

Built the way TorchRL's own offline datasets are (``BaseDatasetExperienceReplay``: a
memmap TensorDict behind a ``TensorStorage`` with an immutable writer), on the layout of
:mod:`srl.data.schema`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data.datasets.common import BaseDatasetExperienceReplay
from torchrl.data.replay_buffers import ImmutableDatasetWriter, RandomSampler, Sampler

from srl.data.schema import HIDDEN_KEYS, MANIFEST, Manifest, observation_keys
from srl.data.storage import (
    PARTS,
    DatasetError,
    TrajectoryStorage,
    check_finite,
    content_hash,
    load_part,
    out_of_range,
    part_rows,
    read_manifest,
    verify_files,
)


class EpisodeSubsetSampler(Sampler):
    """Samples transitions uniformly from the rows of some episodes only.

    Args:
        rows: the storage rows the sampler may return.
        generator: an optional torch generator for reproducible batches.
    """

    def __init__(self, rows: torch.Tensor, generator: torch.Generator | None = None) -> None:
        super().__init__()
        if rows.numel() == 0:
            raise ValueError("EpisodeSubsetSampler needs at least one row.")
        self.rows, self.generator = rows, generator

    def sample(self, storage, batch_size: int):
        pick = torch.randint(len(self.rows), (batch_size,), generator=self.generator)
        return self.rows[pick], {}

    def _empty(self) -> None:
        pass

    def dumps(self, path) -> None:
        raise NotImplementedError

    def loads(self, path) -> None:
        raise NotImplementedError

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state_dict) -> None:
        pass


class TrajectoryDataset(BaseDatasetExperienceReplay):
    """A dataset of Jaco trajectories, opened lazily from disk and checked first.

    Sampling returns transitions: every stored key of step t plus ``("next", <obs>)``,
    the observation after it (rebuilt from step t + 1 of the same episode, or from the
    episode's final observation). Hidden ground-truth keys (``gt_success``) are left out
    unless ``with_ground_truth=True``, which only the annotation simulator and the metrics
    should pass.

    Args:
        path: a directory written by ``srl-generate``.
        batch_size: default sample size.
        sampler: a TorchRL sampler; uniform transitions by default. For slices use
            ``SliceSampler(slice_len=L, traj_key="episode")``.
        transform: applied to sampled batches (e.g. ``RewardRelabel``).
        with_ground_truth: also return the hidden keys.
        check_values: scan float observations for NaN or infinity when opening.
        verify: check every file's sha256 against the manifest when opening (reads every
            byte, in threads, once per process for unchanged files: about a second per
            GB per core); ``False`` skips it (``data.verify=false``). Sizes and entries
            are always checked.
        verify_hash: also recompute the content hash over every key (slower again).
        prefetch: batches to prefetch in background threads.

    The files are opened read-only (copy-on-write maps): nothing done to the returned
    tensors, slice views included, reaches the disk, and the storage refuses ``set``.
    Only the manifest's keys are read; a part holding any other entry is refused.

    Raises:
        DatasetError: naming the file (or the manifest), the key and the problem, for a
            missing or unfinished dataset, a schema-version mismatch (or a version that is
            not an integer), a manifest missing a field or key section, a key of srl's in
            another dtype or shape than srl writes, an ``obs`` its observation keys
            contradict, a missing key, an unknown entry, a file shorter or longer than its
            rows, a checksum mismatch, non-finite observations or a hash mismatch.

    Episode ids (:meth:`episode`, :meth:`episode_rows`, :meth:`subset_sampler`) and storage
    rows out of range raise ``IndexError`` naming them and the valid range; a negative one
    is never wrapped around.

    Examples:
        On a dataset from ``srl-generate``, ``TrajectoryDataset("data/box-cpu",
        batch_size=256).sample()`` is a batch of 256 transitions. Here, two 30-step
        episodes of the scripted expert, written and opened again:

        >>> import tempfile
        >>> from pathlib import Path
        >>> from srl.data import ShardWriter, episode_record, observation_keys
        >>> from srl.envs import ExpertPolicy, make_env
        >>> env = make_env("lift", obs="features", seed=0, expert=True, max_steps=30)
        >>> tmp = tempfile.TemporaryDirectory()
        >>> writer = ShardWriter(Path(tmp.name) / "lift")
        >>> for index in range(2):
        ...     rollout = env.rollout(30, ExpertPolicy(env.action_spec))
        ...     writer.add(index, episode_record(rollout, observation_keys("features")))
        >>> writer.finalise(task="lift", obs="features", generator={}).steps
        60
        >>> ds = TrajectoryDataset(Path(tmp.name) / "lift", batch_size=8)
        >>> ds.sample()["next", "features"].shape
        torch.Size([8, 22])
        >>> env.close(); tmp.cleanup()
    """

    def __init__(
        self,
        path: str | Path,
        *,
        batch_size: int | None = None,
        sampler: Sampler | None = None,
        transform=None,
        with_ground_truth: bool = False,
        check_values: bool = True,
        verify: bool = True,
        verify_hash: bool = False,
        prefetch: int | None = None,
    ) -> None:
        self.root = Path(path)
        self.manifest: Manifest = read_manifest(self.root)
        steps, final, self._episodes = (
            load_part(self.root, part, self.manifest.keys[part], part_rows(self.manifest, part))
            for part in PARTS
        )
        self._steps = steps
        if verify:
            verify_files(self.root, self.manifest.files)
        if check_values:
            check_finite(self.root, "steps", steps)
            check_finite(self.root, "final", final)
        if verify_hash:
            named = [("steps", steps), ("final", final), ("episodes", self._episodes)]
            if content_hash(named) != self.manifest.content_hash:
                self._name_the_hash_mismatch()
        self.obs_keys = observation_keys(self.manifest.obs)
        self.hidden_keys = () if with_ground_truth else HIDDEN_KEYS
        storage = self._make_storage(steps, final)
        super().__init__(
            storage=storage,
            sampler=sampler if sampler is not None else RandomSampler(),
            writer=ImmutableDatasetWriter(),
            batch_size=batch_size,
            transform=transform,
            prefetch=prefetch,
        )

    def _make_storage(self, steps: TensorDictBase, final: TensorDictBase) -> TrajectoryStorage:
        """The storage over the opened ``steps`` and ``final`` parts (a subclass may swap
        columns: :class:`~srl.data.embeddings.EmbeddedDataset`)."""
        return TrajectoryStorage(steps, final, self.obs_keys, self.hidden_keys)

    def _name_the_hash_mismatch(self) -> None:
        """Raises for a content hash that differs: naming the file and key whose sha256
        differs, or else saying that the manifest's hash itself was changed."""
        try:
            verify_files(self.root, self.manifest.files)
        except DatasetError as error:
            raise DatasetError(f"content hash differs from the manifest's: {error}") from None
        raise DatasetError(
            f"{self.root / MANIFEST}: content hash differs from the manifest's, though every "
            "file matches its sha256: the manifest's content_hash (or its file records, with "
            "the files) was changed; restore the manifest from where the dataset came from, or "
            "regenerate the dataset."
        )

    # BaseDatasetExperienceReplay's interface: srl datasets are made locally, never downloaded.
    @property
    def data_path(self) -> Path:
        return self.root

    @property
    def data_path_root(self) -> Path:
        return self.root.parent

    def _is_downloaded(self) -> bool:
        return True

    # ------------------------------------------------------------------ episodes
    @property
    def num_episodes(self) -> int:
        return self.manifest.episodes

    @property
    def episodes(self) -> TensorDictBase:
        """The per-episode table, ``start``, ``length``, ``generator_index`` (and hidden keys)."""
        hidden = [k for k in ("gt_solved",) if k in self._episodes.keys()]
        return self._episodes if not self.hidden_keys else self._episodes.exclude(*hidden)

    def episode_rows(self, episode_ids: Sequence[int] | torch.Tensor) -> torch.Tensor:
        """Storage rows of the given episodes, concatenated in the given order.

        Raises:
            IndexError: naming the ids out of range, and the range.
        """
        ids = torch.as_tensor(episode_ids)
        if ids.is_floating_point() and not torch.equal(ids, ids.round()):
            raise TypeError(f"episode ids are integers, got {ids.reshape(-1)[:5].tolist()}.")
        ids = ids.to(torch.long).reshape(-1)
        if ids.numel() and (ids.min() < 0 or ids.max() >= self.num_episodes):
            raise IndexError(
                out_of_range(
                    "episode id", ids, self.num_episodes, str(self.root), "episodes", "ids"
                )
            )
        starts, lengths = self._episodes.get("start")[ids], self._episodes.get("length")[ids]
        if not ids.numel():
            return torch.zeros(0, dtype=torch.long)
        return torch.cat(
            [torch.arange(s, s + n) for s, n in zip(starts.tolist(), lengths.tolist())]
        )

    def history_rows(self, index: torch.Tensor, frames: int) -> torch.Tensor:
        """``(*index.shape, frames - 1)``: the rows of the ``frames - 1`` steps before each of
        rows ``index``, oldest first, within its episode: before the episode's first step its
        first step again (what TorchRL's ``CatFrames(padding="same")`` gives on the env).

        Raises:
            ValueError: ``frames`` under 1.
        """
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
            raise ValueError(f"frames must be an integer >= 1, got {frames!r}.")
        index = torch.as_tensor(index, dtype=torch.long)
        starts = self._episodes.get("start")[self._storage.row_episodes[index]]
        lags = torch.arange(frames - 1, 0, -1)  # oldest first
        return torch.maximum(index.unsqueeze(-1) - lags, starts.unsqueeze(-1))

    def returns_to_go(self, gamma: float, *, reward_key=("next", "reward")) -> torch.Tensor:
        """Per storage row, the discounted return from that step to its episode's end.

        :math:`G_t = \\sum_{k=0}^{T-1-t} \\gamma^k r_{t+k}`, with :math:`r_t` the reward
        stored under ``reward_key`` in row ``t`` (the reward of the transition out of
        step ``t``). Computed in float64, returned as ``(len(self),)`` float32; a row's
        value does not look past its own episode's last row.

        Raises:
            DatasetError: if the dataset has no ``reward_key`` (not relabelled).
        """
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}.")
        if reward_key not in self._steps.keys(include_nested=True):
            raise DatasetError(f"{self.root}: no {reward_key!r} to compute returns from.")
        reward = torch.as_tensor(self._steps.get(reward_key)).reshape(-1).double()
        out = torch.empty_like(reward)
        starts, lengths = (
            self._episodes.get("start").tolist(),
            self._episodes.get("length").tolist(),
        )
        for start, length in zip(starts, lengths, strict=True):
            powers = gamma ** torch.arange(length, dtype=torch.float64)
            tail = reward[start : start + length] * powers  # r_k γ^k, k from the episode start
            # G_t = sum_{k >= t} r_k γ^(k - t) = (reverse cumsum of r_k γ^k)_t / γ^t
            out[start : start + length] = tail.flip(0).cumsum(0).flip(0) / powers
        return out.float()

    def episode(self, episode_id: int) -> TensorDict:
        """One whole episode as transitions ``[T]``, next observations included."""
        return self._storage.get(self.episode_rows([episode_id]))

    def split(self, fraction: float, *, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
        """Randomly splits the episode ids into two disjoint sets, ``fraction`` in the first."""
        if not 0.0 < fraction < 1.0:
            raise ValueError(f"fraction must lie in (0, 1), got {fraction}.")
        perm = torch.randperm(self.num_episodes, generator=torch.Generator().manual_seed(seed))
        cut = round(fraction * self.num_episodes)
        return perm[:cut].sort().values, perm[cut:].sort().values

    def subset_sampler(self, episode_ids, *, seed: int | None = None) -> EpisodeSubsetSampler:
        """A sampler of transitions from the given episodes only (pass it to a new dataset)."""
        generator = None if seed is None else torch.Generator().manual_seed(seed)
        return EpisodeSubsetSampler(self.episode_rows(episode_ids), generator)
