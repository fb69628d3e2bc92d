"""Q(s, a) heads on an encoder's output and an action: scalar, or categorical (C51).

The categorical head predicts a distribution over ``num_atoms`` evenly spaced
returns in ``[v_min, v_max]`` (Bellemare et al. 2017) and its mean as Q.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import Tensor, nn

from srl.nets.encoders import EMBEDDING_KEY
from srl.nets.mlp import make_mlp
from srl.nets.precision import Precision

CriticHead = Literal["scalar", "categorical"]
CRITIC_HEADS = ("scalar", "categorical")


class QValueHead(nn.Module):
    """MLP from the concatenated inputs (embedding, then action) to Q: ``(*batch, 1)``.

    Args:
        in_dim: size of the observation inputs (the encoder's ``out_dim``).
        action_dim: action size.
        hidden_dims: MLP hidden widths.
        layer_norm: LayerNorm in the MLP.
        precision: the MLP's arithmetic (:mod:`srl.nets.precision`).

    Examples:
        >>> head = QValueHead(4, 9, hidden_dims=(8,))
        >>> head(torch.zeros(2, 4), torch.zeros(2, 9)).shape
        torch.Size([2, 1])
    """

    def __init__(
        self,
        in_dim: int,
        action_dim: int,
        *,
        hidden_dims: Sequence[int] = (256, 256),
        layer_norm: bool = True,
        precision: Precision = "fp32",
    ) -> None:
        super().__init__()
        self.net = make_mlp(
            in_dim + action_dim, 1, hidden_dims=hidden_dims, layer_norm=layer_norm,
            precision=precision,
        )  # fmt: skip

    def forward(self, *inputs: Tensor) -> Tensor:
        return self.net(torch.cat(inputs, dim=-1))


class CategoricalQValueHead(nn.Module):
    """C51-style head: logits over the atoms ``support`` and Q = Σᵢ softmax(logits)ᵢ·zᵢ.

    Args:
        in_dim: size of the observation inputs.
        action_dim: action size.
        num_atoms: number of atoms (C51: 51).
        v_min: smallest atom. The default suits 0/1 rewards: returns lie in
            ``[0, 1 / (1 - γ)]``, which is ``[0, 100]`` for ``γ = 0.99``.
        v_max: largest atom.
        hidden_dims: MLP hidden widths.
        layer_norm: LayerNorm in the MLP.
        precision: the MLP's arithmetic (:mod:`srl.nets.precision`); the logits it returns
            are float32, so the softmax and the loss are too.

    Attributes:
        support: buffer of shape ``(num_atoms,)``, ``linspace(v_min, v_max)``.

    Examples:
        >>> head = CategoricalQValueHead(4, 9, num_atoms=11, v_min=0.0, v_max=10.0)
        >>> q, logits = head(torch.zeros(2, 4), torch.zeros(2, 9))
        >>> q.shape, logits.shape
        (torch.Size([2, 1]), torch.Size([2, 11]))
    """

    def __init__(
        self,
        in_dim: int,
        action_dim: int,
        *,
        num_atoms: int = 51,
        v_min: float = 0.0,
        v_max: float = 100.0,
        hidden_dims: Sequence[int] = (256, 256),
        layer_norm: bool = True,
        precision: Precision = "fp32",
    ) -> None:
        super().__init__()
        if num_atoms < 2 or not v_min < v_max:
            raise ValueError(
                f"need num_atoms >= 2 and v_min < v_max, got {num_atoms}, {v_min}, {v_max}."
            )
        self.net = make_mlp(
            in_dim + action_dim, num_atoms, hidden_dims=hidden_dims, layer_norm=layer_norm,
            precision=precision,
        )  # fmt: skip
        self.register_buffer("support", torch.linspace(v_min, v_max, num_atoms))

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Returns ``(q, logits)``: ``(*batch, 1)`` and ``(*batch, num_atoms)``."""
        logits = self.net(torch.cat(inputs, dim=-1))
        q = (logits.softmax(dim=-1) * self.support).sum(dim=-1, keepdim=True)
        return q, logits


def make_critic(
    in_dim: int,
    action_dim: int,
    *,
    head: CriticHead = "scalar",
    in_keys: Sequence[NestedKey] = (EMBEDDING_KEY,),
    action_key: NestedKey = "action",
    value_key: NestedKey = "state_action_value",
    logits_key: NestedKey = "state_action_value_logits",
    **kwargs,
) -> TensorDictModule:
    """Wraps a Q head to read ``(*in_keys, action_key)`` and write Q (and logits).

    Args:
        in_dim: total size of the ``in_keys`` entries.
        action_dim: action size.
        head: ``"scalar"`` (:class:`QValueHead`, MSE critic) or ``"categorical"``
            (:class:`CategoricalQValueHead`, distributional critic).
        in_keys: observation inputs; the encoder's output by default.
        action_key: action input.
        value_key: where Q is written, ``(*batch, 1)``.
        logits_key: where the categorical head's logits are written.
        **kwargs: passed to the head class (``hidden_dims``, ``num_atoms``, ...).

    Returns:
        A :class:`~tensordict.nn.TensorDictModule`.

    Examples:
        >>> from tensordict import TensorDict
        >>> critic = make_critic(4, 9, head="categorical", num_atoms=5, hidden_dims=(8,))
        >>> td = TensorDict(embedding=torch.zeros(3, 4), action=torch.zeros(3, 9), batch_size=[3])
        >>> critic(td)["state_action_value_logits"].shape
        torch.Size([3, 5])
    """
    keys = [*in_keys, action_key]
    if head == "scalar":
        return TensorDictModule(QValueHead(in_dim, action_dim, **kwargs), keys, [value_key])
    if head == "categorical":
        return TensorDictModule(
            CategoricalQValueHead(in_dim, action_dim, **kwargs), keys, [value_key, logits_key]
        )
    raise ValueError(f"head={head!r} is not allowed; choose one of: {', '.join(CRITIC_HEADS)}.")
