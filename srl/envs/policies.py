"""The scripted expert as a TorchRL policy (TensorDict in, ``action`` out)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Bounded


class ExpertPolicy(TensorDictModuleBase):
    """Acts with the scripted expert's action, plus optional Gaussian noise.

    The expert runs inside the env, next to the simulator it reads (build the env with
    ``make_env(..., expert=True)``), and writes its clean action to ``expert_action``.
    This policy copies it to ``action``, adding noise of standard deviation
    ``noise`` times each action bound, clipped to the bounds. Because the expert lives
    in the env, the policy works unchanged in ``ParallelEnv`` and multi-process
    collectors.

    Args:
        action_spec: the env's bounded action spec.
        noise: noise scale as a fraction of the action bound (0 = the expert itself).
        seed: seeds the noise.

    Examples:
        >>> from srl.envs import ExpertPolicy, make_env
        >>> env = make_env("lift", obs="features", seed=0, expert=True)
        >>> td = env.rollout(3, ExpertPolicy(env.action_spec))
        >>> bool((td["action"] == td["expert_action"]).all())
        True
    """

    in_keys = ["expert_action"]
    out_keys = ["action"]

    def __init__(self, action_spec: Bounded, *, noise: float = 0.0, seed: int = 0) -> None:
        super().__init__()
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}.")
        self.noise = float(noise)
        # Held as lists and the generator made lazily: the policy has no weights, and
        # multi-process collectors pickle it into their workers, where shared tensors fail.
        self.low = action_spec.space.low.tolist()
        self.high = action_spec.space.high.tolist()
        self.seed = seed
        self._generator: torch.Generator | None = None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if "expert_action" not in tensordict.keys():
            raise KeyError(
                "ExpertPolicy needs the 'expert_action' key: build the env with "
                "make_env(..., expert=True)."
            )
        action = tensordict.get("expert_action")
        if self.noise > 0:
            if self._generator is None:
                self._generator = torch.Generator().manual_seed(self.seed)
            low, high = torch.tensor(self.low), torch.tensor(self.high)
            eps = torch.randn(action.shape, generator=self._generator, dtype=action.dtype)
            action = (action + self.noise * high * eps).clamp(low, high)
        tensordict.set("action", action)
        return tensordict
