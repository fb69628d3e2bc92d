"""Reward models: a transition TensorDict to R(s') in [0, 1], the reward of its next state.

Every model declares the keys it reads and checks them, saves itself with its
constructor settings, and loads back with weights-only ``torch.load``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import torch
from tensordict import NestedKey, TensorDictBase
from torch import Tensor, nn

from srl.nets.precision import native_precision
from srl.rewards.nets import RewardHead, input_keys

FORMAT = "srl.reward_model/1"
#: Rows per chunk when a pixel head scores many on a CPU: a chunk's conv maps (32 channels,
#: 31x31, both cameras: 31 MB at 128 rows) stay near a last-level cache. 4096-row chunks
#: scored 1.7x fewer frames/s on a 2-core EPYC (``benchmarks/relabel_throughput.py``).
PIXEL_CPU_CHUNK = 128
_REGISTRY: dict[str, type[RewardModel]] = {}
log = logging.getLogger(__name__)

__all__ = [
    "DemoLookupReward",
    "MeanReward",
    "NetReward",
    "RewardInputError",
    "RewardModel",
    "load_reward_model",
]


class RewardInputError(ValueError):
    """A reward model got a TensorDict without the keys, shapes or dtypes it reads."""


def _name(key: NestedKey) -> str:
    return repr(key if isinstance(key, str) else tuple(key))


class RewardModel(nn.Module):
    """Base class: ``forward(td)`` -> ``(*td.batch_size, 1)`` rewards in [0, 1].

    ``td`` is a transition (root keys and ``"next"``), as a replay buffer samples it.
    Subclasses set ``kind``, implement :meth:`reward` and :meth:`config` (the JSON-able
    keyword arguments that rebuild them) and list :attr:`in_keys` with their
    :attr:`input_specs` (trailing shape, dtype), which :meth:`check` enforces.
    """

    kind: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind:
            _REGISTRY[cls.kind] = cls

    @property
    def input_specs(self) -> dict[NestedKey, tuple[tuple[int, ...], torch.dtype | None]]:
        raise NotImplementedError

    @property
    def in_keys(self) -> list[NestedKey]:
        return list(self.input_specs)

    def expected(self) -> str:
        """The keys read, with their shapes and dtypes, for error messages."""
        parts = []
        for key, (shape, dtype) in self.input_specs.items():
            kind = str(dtype).removeprefix("torch.") if dtype is not None else "any dtype"
            parts.append(f"{_name(key)}: {kind} (..., {', '.join(map(str, shape))})")
        return "; ".join(parts)

    def check(self, td: TensorDictBase) -> None:
        """Raises :class:`RewardInputError` naming the expected keys if ``td`` lacks them."""
        present = set(td.keys(include_nested=True, leaves_only=True))
        missing = [
            k for k in self.input_specs if (k if isinstance(k, str) else tuple(k)) not in present
        ]
        if missing:
            raise RewardInputError(
                f"{type(self).__name__} reads {self.expected()}; missing "
                f"{', '.join(map(_name, missing))} (got keys {sorted(map(_name, present))})."
            )
        for key, (shape, dtype) in self.input_specs.items():
            value = td.get(key)
            if tuple(value.shape[value.ndim - len(shape) :]) != tuple(shape) or (
                value.ndim - len(shape) != td.batch_dims
            ):
                raise RewardInputError(
                    f"{type(self).__name__} reads {self.expected()}; got {_name(key)} of "
                    f"shape {tuple(value.shape)} for a batch of {tuple(td.batch_size)}."
                )
            if dtype is not None and value.dtype != dtype:
                raise RewardInputError(
                    f"{type(self).__name__} reads {self.expected()}; got {_name(key)} of "
                    f"dtype {value.dtype}."
                )

    def forward(self, td: TensorDictBase) -> Tensor:
        self.check(td)
        return self.reward(td)

    def reward(self, td: TensorDictBase) -> Tensor:
        raise NotImplementedError

    def chunk_rows(self) -> int:
        """Rows per no-grad chunk when scoring many (V, or a whole dataset to relabel)."""
        return 4096

    def config(self) -> dict:
        raise NotImplementedError

    def to_dict(self) -> dict:
        """Everything :func:`load_reward_model` needs: kind, settings and tensors."""
        return {
            "format": FORMAT,
            "kind": self.kind,
            "config": self.config(),
            "state_dict": self.state_dict(),
        }

    def save(self, path: str | Path) -> None:
        torch.save(self.to_dict(), path)


def build_reward_model(kind: str, config: dict) -> RewardModel:
    if kind not in _REGISTRY:
        raise ValueError(f"unknown reward model kind {kind!r}; known: {', '.join(_REGISTRY)}.")
    return _REGISTRY[kind](**config)


def reward_model_from_dict(data: dict, device: str | torch.device = "cpu") -> RewardModel:
    """The model ``data`` (:meth:`RewardModel.to_dict`) holds, for ``device``: a pixel net
    trained in bf16 scores in fp32 where ``device`` has no native bfloat16
    (:func:`~srl.nets.precision.native_precision`, logged), as ``auto`` chooses there."""
    if data.get("format") != FORMAT:
        raise ValueError(f"not an srl reward model (format {data.get('format')!r}).")
    model = build_reward_model(data["kind"], data["config"])
    model.load_state_dict(data["state_dict"])
    if native_precision(model, device):
        log.warning(
            "%s reward model: trained in bf16; %s has no native bfloat16 (emulated, many "
            "times slower), so it scores in fp32", data["kind"], device,
        )  # fmt: skip
    return model.eval()


def load_reward_model(path: str | Path, *, map_location: str | torch.device = "cpu") -> RewardModel:
    """Loads a model written by :meth:`RewardModel.save`, or the model inside a file written
    by :meth:`~srl.rewards.RewardRelabel.save` (``torch.load(weights_only=True)``)."""
    data = torch.load(path, map_location=map_location, weights_only=True)
    if isinstance(data, dict) and isinstance(data.get("model"), dict) and "format" in data:
        data = data["model"]  # a RewardRelabel file: its settings, then the model
    return reward_model_from_dict(data, map_location)


class NetReward(RewardModel):
    """A learned reward: :class:`~srl.rewards.nets.RewardHead` over the next observation.

    Args:
        obs: ``"features"`` or ``"pixels"``: what the head reads under ``"next"``.
        features_dim: size of ``features`` (features only).
        image_size: camera height and width (pixels only).
        **head_kwargs: passed to :class:`RewardHead`.

    Examples:
        >>> from tensordict import TensorDict
        >>> model = NetReward("features", features_dim=4)
        >>> td = TensorDict({"next": {"features": torch.zeros(3, 4),
        ...                           "proprio": torch.zeros(3, 36)}}, batch_size=[3])
        >>> model(td).shape
        torch.Size([3, 1])
    """

    kind = "net"

    def __init__(
        self, obs: str, *, features_dim: int | None = None, image_size: int = 64, **head_kwargs
    ) -> None:
        super().__init__()
        self.obs, self.features_dim, self.image_size = obs, features_dim, image_size
        self.head_kwargs = dict(head_kwargs)
        if "hidden_dims" in self.head_kwargs:
            self.head_kwargs["hidden_dims"] = list(self.head_kwargs["hidden_dims"])
        self.head = RewardHead(obs, features_dim=features_dim, **head_kwargs)
        self.keys = input_keys(obs)

    @property
    def input_specs(self):
        proprio = self.head.proprio_mean.shape[0]
        if self.obs == "features":
            return {
                ("next", "features"): ((self.features_dim,), torch.float32),
                ("next", "proprio"): ((proprio,), torch.float32),
            }
        image = ((self.image_size, self.image_size, 3), torch.uint8)
        return {
            ("next", "pixels_front"): image,
            ("next", "pixels_hand"): image,
            ("next", "proprio"): ((proprio,), torch.float32),
        }

    def logits(self, *inputs: Tensor) -> Tensor:
        """The head on raw tensors (the training loop's path, unchecked)."""
        return self.head(*inputs)

    def reward(self, td: TensorDictBase) -> Tensor:
        return torch.sigmoid(self.head(*(td.get(("next", k)) for k in self.keys)))

    def chunk_rows(self) -> int:
        """:data:`PIXEL_CPU_CHUNK` rows for a pixel head on a CPU, else 4096."""
        on_cpu = self.head.proprio_mean.device.type == "cpu"
        return PIXEL_CPU_CHUNK if self.obs == "pixels" and on_cpu else super().chunk_rows()

    def config(self) -> dict:
        return {
            "obs": self.obs, "features_dim": self.features_dim, "image_size": self.image_size,
            **self.head_kwargs,
        }  # fmt: skip


class MeanReward(RewardModel):
    """The mean of several reward models' R (TGR-i's final model: (R^A_i + R^B_i) / 2).

    Args:
        members: the models, all reading the same keys; or ``member_configs`` (kind and
            config of each) when loading.
    """

    kind = "mean"

    def __init__(
        self, members: Sequence[RewardModel] | None = None, *, member_configs: list | None = None
    ) -> None:
        super().__init__()
        if members is None:
            members = [build_reward_model(c["kind"], c["config"]) for c in member_configs or []]
        if not members:
            raise ValueError("MeanReward needs at least one member.")
        self.members = nn.ModuleList(members)

    @property
    def input_specs(self):
        specs = {}
        for member in self.members:
            specs.update(member.input_specs)
        return specs

    def reward(self, td: TensorDictBase) -> Tensor:
        return torch.stack([m.reward(td) for m in self.members]).mean(0)

    def chunk_rows(self) -> int:
        return min(m.chunk_rows() for m in self.members)

    def config(self) -> dict:
        return {"member_configs": [{"kind": m.kind, "config": m.config()} for m in self.members]}


class DemoLookupReward(RewardModel):
    """SQIL's memorised reward (eq. 1): 1 on every step of a demonstration, else 0.

    Nothing is learned: it looks up the row's ``episode`` id, so it applies to the
    dataset it was annotated on (on an env, or on V, every step gets 0).

    Args:
        episodes: the ids of D_E.
    """

    kind = "demo_lookup"

    def __init__(self, episodes: Sequence[int]) -> None:
        super().__init__()
        self.episodes = [int(e) for e in episodes]
        self.register_buffer(
            "_ids", torch.tensor(self.episodes, dtype=torch.long), persistent=False
        )

    @property
    def input_specs(self):
        return {"episode": ((), None)}

    def reward(self, td: TensorDictBase) -> Tensor:
        episode = td.get("episode").long()
        return torch.isin(episode, self._ids.to(episode.device)).float().unsqueeze(-1)

    def config(self) -> dict:
        return {"episodes": self.episodes}


class ConstantReward(RewardModel):
    """R = ``value`` on every row, whatever it holds (the ``constant`` baseline: a reward
    that says nothing, to show how much a task's result depends on the reward at all).

    Args:
        value: the reward of every row.
    """

    kind = "constant"

    def __init__(self, value: float = 1.0) -> None:
        super().__init__()
        self.value = float(value)

    @property
    def input_specs(self):
        return {"episode": ((), None)}  # read for the batch's shape only

    def reward(self, td: TensorDictBase) -> Tensor:
        episode = td.get("episode")
        return torch.full((*episode.shape, 1), self.value, device=episode.device)

    def config(self) -> dict:
        return {"value": self.value}
