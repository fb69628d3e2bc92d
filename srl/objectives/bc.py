"""Behaviour cloning on D_E, the paper's baseline: TorchRL's ``BCLoss`` on srl's actor.

``BCLoss`` here adds what the pipeline needs to TorchRL's: a shared encoder in front of
the actor, and an error that names both sizes when the data's actions do not fit it;
TorchRL's options (``loss_function``, ``reduction``) pass through.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torch import Tensor
from torchrl.objectives import BCLoss as _TorchRLBCLoss


class BCLoss(_TorchRLBCLoss):
    r"""Negative log-likelihood of the logged actions: :math:`L = -\mathbb{E}_{(s,a)\sim D_E}[\log\pi(a\mid s)]`.

    This is CRR with ``f = 1`` and no critic. With ``encoder_network``, the actor is run
    as ``encoder -> actor`` (one :class:`~tensordict.nn.ProbabilisticTensorDictSequential`),
    so BC trains the encoder too and :attr:`policy` acts from raw observations.

    Args:
        actor_network: a :class:`~tensordict.nn.ProbabilisticTensorDictSequential`, e.g.
            :func:`~srl.nets.actor.make_actor`.

    Keyword Args:
        encoder_network: optional encoder whose ``out_keys`` the actor reads.
        loss_function: TorchRL's: ``None`` (the negative log-likelihood above), ``"l1"``,
            ``"l2"``/``"mse"``, ``"smooth_l1"`` or a callable, on the actor's action
            against the logged one (elementwise, so ``reduction="none"`` keeps the
            action dimension).
        reduction: TorchRL's ``"mean"`` (default), ``"sum"`` or ``"none"``.

    Output keys: ``loss_bc``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from srl.nets import make_actor, make_encoder
        >>> encoder = make_encoder("features", features_dim=5, embed_dim=8)
        >>> loss = BCLoss(make_actor(8, -torch.ones(9), torch.ones(9)), encoder_network=encoder)
        >>> batch = TensorDict(features=torch.randn(4, 5), proprio=torch.randn(4, 36),
        ...                    action=torch.zeros(4, 9), batch_size=[4])
        >>> loss(batch)["loss_bc"].shape
        torch.Size([])
    """

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        *,
        encoder_network: TensorDictModule | None = None,
        loss_function: Callable[[Tensor, Tensor], Tensor]
        | Literal["l1", "l2", "mse", "smooth_l1", "cross_entropy"]
        | None = None,
        reduction: Literal["mean", "sum", "none"] | None = None,
    ) -> None:
        spec = getattr(actor_network, "spec", None)
        action_spec = None if spec is None else spec.get(actor_network.out_keys[-1], None)
        self.action_dim = None if action_spec is None else int(action_spec.shape[-1])
        if encoder_network is not None:
            actor_network = ProbabilisticTensorDictSequential(
                encoder_network, *actor_network.module
            )
        super().__init__(actor_network, loss_function=loss_function, reduction=reduction)

    @property
    def observation_keys(self) -> list[NestedKey]:
        """The root keys the policy reads."""
        return [k for k in self.actor_network.in_keys if k != self.tensor_keys.action]

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.tensor_keys.action)
        if self.action_dim is not None and action.shape[-1] != self.action_dim:
            raise ValueError(
                f"the batch's {self.tensor_keys.action!r} has {action.shape[-1]} dimensions "
                f"but the actor's actions have {self.action_dim}."
            )
        return super().forward(tensordict)
