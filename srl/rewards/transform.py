"""``RewardRelabel``: a TorchRL transform that writes a reward model's R into ``("next", "reward")``.

On an env (``TransformedEnv``), on sampled batches (``rb.append_transform``) and over a
whole storage in batched no-grad chunks (:meth:`RewardRelabel.relabel`).
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Composite
from torchrl.envs.transforms import Transform

from srl.rewards.models import RewardModel, reward_model_from_dict

FORMAT = "srl.reward_relabel/1"

__all__ = ["RewardRelabel"]


class RewardRelabel(Transform):
    """Relabels transitions with a trained reward model, never training it.

    ``("next", "reward")`` becomes R(s') of the next observation (or ``[R >= threshold]``
    in {0, 1}); the reward that was there is kept under ``("next", original_key)``.
    The model runs under ``torch.no_grad`` in eval mode.

    On an env (single or batched, alone or in a ``Compose``) the reward spec becomes a
    float32 ``Bounded`` in [0, 1] and ``original_key`` an observation with the env's old
    reward spec (zero on reset); :attr:`out_keys` lists both keys it writes.

    Args:
        model: a :class:`~srl.rewards.RewardModel` (``load_reward_model(path)``).
        threshold: if set, write ``float(R >= threshold)``.
        original_key: where the previous reward goes, under ``"next"``; ``None`` drops it.
        reward_key: the reward key written, under ``"next"``.

    Examples:
        On sampled batches of any TorchRL replay buffer whose rows hold ``("next", obs)``::

            rb.append_transform(RewardRelabel(load_reward_model("reward_model.pt")))

        On an env, the rollout's reward is the model's::

            env = TransformedEnv(make_env("lift", obs="features"), RewardRelabel(model))

        Over a whole storage, in chunks, returning ``(N, 1)`` rewards::

            rewards = RewardRelabel(model).relabel(dataset)
    """

    def __init__(
        self,
        model: RewardModel,
        *,
        threshold: float | None = None,
        original_key: str | None = "reward_original",
        reward_key: str = "reward",
    ) -> None:
        if threshold is not None and not 0.0 < threshold < 1.0:
            raise ValueError(f"threshold must lie in (0, 1) or be None, got {threshold}.")
        obs_keys = [k[1] for k in model.in_keys if isinstance(k, tuple) and k[0] == "next"]
        out_keys = [reward_key] + ([original_key] if original_key is not None else [])
        super().__init__(in_keys=obs_keys, out_keys=out_keys)
        self.model = model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.threshold, self.original_key, self.reward_key = threshold, original_key, reward_key

    # ------------------------------------------------------------------ core
    @torch.no_grad()
    def rewards(self, td: TensorDictBase) -> Tensor:
        """R (or its threshold) of the transitions ``td``: ``(*td.batch_size, 1)`` float32."""
        self.model.eval()
        param = next(self.model.parameters(), None)
        if param is not None and td.device != param.device:
            td = td.to(param.device)
        r = self.model(td)
        if self.threshold is not None:
            r = (r >= self.threshold).float()
        return r.float()

    def _write(self, nxt: TensorDictBase, reward: Tensor) -> TensorDictBase:
        old = nxt.get(self.reward_key, None)
        if self.original_key is not None and old is not None:
            nxt.set(self.original_key, old)
        device = nxt.device or (old.device if old is not None else None)
        nxt.set(self.reward_key, reward if device is None else reward.to(device))
        return nxt

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Replay-buffer path: ``tensordict`` is a whole transition (root and ``"next"``)."""
        reward = self.rewards(tensordict)
        self._write(tensordict.get("next"), reward)
        return tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        """Env path (``env.step``, ``Compose._call``): the next step's TensorDict, its
        observations at the root, as the model reads them under ``"next"``."""
        transition = TensorDict({"next": next_tensordict}, batch_size=next_tensordict.batch_size)
        return self._write(next_tensordict, self.rewards(transition))

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        # The original reward is declared as an observation (as TorchRL's RewardSum
        # declares its running sum), so a reset state carries it too: zero, no step yet.
        # The parent's spec already has the env's batch dims (RewardSum's zero() too).
        if self.original_key is not None and self.parent is not None:
            spec = self.parent.full_reward_spec[self.reward_key]  # what the key copies
            tensordict_reset.set(self.original_key, spec.zero())
        return tensordict_reset

    def transform_output_spec(self, output_spec: Composite) -> Composite:
        """The original reward keeps the env's reward spec, as an observation; the new
        reward is a float32 in [0, 1], every :class:`~srl.rewards.RewardModel`'s range
        (``{0, 1}`` with ``threshold``)."""
        reward_spec = output_spec["full_reward_spec"][self.reward_key]
        if self.original_key is not None:
            output_spec["full_observation_spec"][self.original_key] = reward_spec.clone()
        output_spec["full_reward_spec"][self.reward_key] = Bounded(
            low=0.0,
            high=1.0,
            shape=reward_spec.shape,
            dtype=torch.float32,
            device=reward_spec.device,
        )
        return output_spec

    # ------------------------------------------------------------------ bulk
    @torch.no_grad()
    def relabel(
        self,
        storage,
        *,
        batch_size: int | None = None,
        rows: Tensor | None = None,
        write: bool = False,
    ) -> Tensor:
        """R of every row of a storage (or of ``rows``), in batched no-grad chunks.

        Args:
            storage: a TorchRL storage or replay buffer (``TrajectoryDataset`` included)
                whose rows hold the model's keys (e.g. ``("next", "features")``).
            batch_size: rows per chunk; ``None``: the model's
                (:meth:`~srl.rewards.models.RewardModel.chunk_rows`).
            rows: the rows to relabel (all by default).
            write: also write the rewards into the storage's ``("next", reward_key)``
                (keeping the old ones under ``original_key``); a read-only dataset
                such as ``TrajectoryDataset`` refuses.

        Returns:
            ``(rows, 1)`` float32 rewards, in row order.
        """
        store = getattr(storage, "storage", storage)
        if callable(store):  # ReplayBuffer.storage is a property; some versions a method
            store = store()
        n = len(store)
        rows = torch.arange(n) if rows is None else torch.as_tensor(rows, dtype=torch.long)
        out = torch.empty(len(rows), 1)
        batch_size = batch_size or self.model.chunk_rows()
        for start in range(0, len(rows), batch_size):
            idx = rows[start : start + batch_size]
            out[start : start + len(idx)] = self.rewards(store.get(idx)).reshape(-1, 1).cpu()
        if write:
            data = getattr(store, "_storage", None)
            if not isinstance(data, TensorDictBase) or type(store).__name__ == "TrajectoryStorage":
                raise TypeError(
                    f"cannot write rewards into a {type(store).__name__}: srl datasets are "
                    "read-only; keep the returned tensor, or relabel sampled batches with "
                    "rb.append_transform(RewardRelabel(model))."
                )
            nxt = data.get("next")
            reward = nxt.get(self.reward_key)
            if self.original_key is not None:
                if self.original_key not in nxt.keys():
                    nxt.set(self.original_key, reward.clone())
                else:
                    nxt.get(self.original_key)[rows] = reward[rows]
            reward[rows] = out.to(reward.dtype)
        return out

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "threshold": self.threshold,
            "original_key": self.original_key,
            "reward_key": self.reward_key,
            "model": self.model.to_dict(),
        }

    def save(self, path: str | Path) -> None:
        """Writes the transform's settings with its model (see :meth:`load`)."""
        torch.save(self.to_dict(), path)

    @classmethod
    def load(
        cls, path: str | Path, *, map_location: str | torch.device = "cpu", **overrides
    ) -> RewardRelabel:
        """Loads a saved transform, or a bare saved reward model, with weights-only ``torch.load``.

        ``overrides`` (``threshold=...`` etc.) replace the saved settings. A pixel net
        trained in bf16 scores in fp32 on a ``map_location`` without native bfloat16
        (:func:`~srl.rewards.models.reward_model_from_dict`).
        """
        data = torch.load(path, map_location=map_location, weights_only=True)
        if data.get("format") == FORMAT:
            settings = {k: data[k] for k in ("threshold", "original_key", "reward_key")}
            model = reward_model_from_dict(data["model"], map_location)
        else:
            settings, model = {}, reward_model_from_dict(data, map_location)
        settings.update(overrides)
        return cls(model, **settings)
