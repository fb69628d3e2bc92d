"""Acting with a trained loss's actor: its current online parameters, in eval mode."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import LossModule

from srl.nets.precision import precision_of


class ActorPolicy(TensorDictModuleBase):
    """The actor of ``loss`` (after its encoder, if any), acting with the online parameters.

    It follows training without copies (the loss is not a submodule), runs the networks
    in eval mode (no image augmentation) and in float32 (:func:`srl.nets.precision.precision_of`;
    the weights are float32 whatever the training precision) and restores both, and acts
    with the distribution's mode unless ``exploration`` says otherwise.

    Args:
        loss: a :class:`~srl.objectives.CRRLoss`, :class:`~srl.objectives.D4PGLoss` or
            :class:`~srl.objectives.BCLoss`.
        exploration: TorchRL exploration type while acting.

    Examples:
        >>> from tensordict import TensorDict
        >>> from srl.nets import make_actor
        >>> from srl.objectives import BCLoss
        >>> actor = make_actor(3, -torch.ones(2), torch.ones(2), in_keys=["observation"])
        >>> policy = ActorPolicy(BCLoss(actor))
        >>> policy(TensorDict(observation=torch.zeros(3), batch_size=[]))["action"].shape
        torch.Size([2])
    """

    def __init__(
        self, loss: LossModule, *, exploration: ExplorationType = ExplorationType.DETERMINISTIC
    ) -> None:
        super().__init__()
        self.__dict__["loss"] = loss
        self.exploration = exploration
        self.in_keys = list(loss.observation_keys)
        self.out_keys = [loss.tensor_keys.action]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        loss = self.loss
        encoder = getattr(loss, "encoder_network", None)
        modules = [m for m in (loss.actor_network, encoder) if m is not None]
        modes = [m.training for m in modules]
        for module in modules:
            module.eval()
        try:
            with precision_of(modules, "fp32"):
                td = tensordict
                if encoder is not None:
                    td = loss._encode(tensordict, loss.encoder_network_params)
                with set_exploration_type(self.exploration):
                    with loss.actor_network_params.to_module(loss.actor_network):
                        out = loss.actor_network(td.copy())
        finally:
            for module, mode in zip(modules, modes):
                module.train(mode)
        tensordict.set(self.out_keys[0], out.get(loss.tensor_keys.action))
        return tensordict
