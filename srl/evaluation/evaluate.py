"""``evaluate(policy, env, episodes)``: roll a policy out and count solved episodes.

An episode counts as a success when the env reports it solved (``("next", "solved")``
at any step; JacoEnv's flag is sticky once the success has been held), as in the paper.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

Policy = Callable[[TensorDictBase], TensorDictBase]


@dataclass
class EvalResult:
    """Per-episode outcomes and their summaries.

    Attributes:
        success_rate: fraction of episodes solved, in ``[0, 1]``.
        return_mean: mean undiscounted return.
        successes: per episode, whether it was solved.
        returns: per episode, the undiscounted return.
        lengths: per episode, the number of steps.
    """

    success_rate: float
    return_mean: float
    successes: list[bool] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


@torch.no_grad()
def evaluate(
    policy: Policy,
    env: EnvBase,
    episodes: int,
    *,
    max_steps: int | None = None,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
    success_key: NestedKey = "solved",
    reward_key: NestedKey = "reward",
    step_callback: Callable[[int, EnvBase], None] | None = None,
) -> EvalResult:
    """Runs ``episodes`` episodes of ``policy`` in ``env``, one after the other.

    Each episode starts from ``env.reset()``, so a seeded env gives the same start
    states to every policy evaluated on a freshly built copy of it.

    Args:
        policy: maps a tensordict with the env's observations to one with ``"action"``
            (a TorchRL actor, :class:`~srl.objectives.CriticWeightedPolicy`, ...).
        env: a TorchRL env with a ``success_key`` entry and a reward.
        episodes: how many episodes (>= 1).
        max_steps: rollout cap; the env's own ``tracker.max_steps`` if it has one, else 1000.
        exploration: TorchRL's exploration type while acting; deterministic (the
            actor's mode) by default.
        success_key: the per-step flag that marks an episode solved.
        reward_key: the per-step reward, read under ``"next"``.
        step_callback: called after every step as ``step_callback(episode, env)``, with the
            episode's index from 0 (e.g. to read the simulator's state: the failure-mode
            study, ``studies/failure_modes.py``).

    Returns:
        An :class:`EvalResult`.

    Raises:
        ValueError: if ``episodes < 1`` or the env emits no ``success_key``.

    Examples:
        The scripted expert on one seeded lift episode (a trained actor goes the same
        way, e.g. ``evaluate(actor, env, 50)``):

        >>> from srl.envs import ExpertPolicy, make_env
        >>> env = make_env("lift", obs="features", seed=1000, expert=True)
        >>> result = evaluate(ExpertPolicy(env.action_spec), env, 1)
        >>> result.success_rate, result.lengths
        (1.0, [180])
        >>> env.close()
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}.")
    if max_steps is None:
        tracker = getattr(env, "tracker", None)
        max_steps = getattr(tracker, "max_steps", 1000)
    result = EvalResult(success_rate=0.0, return_mean=0.0)
    # a policy on another device than the env (a GPU-trained agent, a CPU env): TorchRL
    # casts each step's tensordict there and back; same device: no per-step cast
    parameter = next(iter(policy.parameters()), None) if hasattr(policy, "parameters") else None
    cast = parameter is not None and parameter.device != torch.device(env.device or "cpu")
    with set_exploration_type(exploration):
        for episode in range(episodes):
            callback = None
            if step_callback is not None:
                callback = lambda env, _td, episode=episode: step_callback(episode, env)
            td = env.rollout(
                max_steps, policy, break_when_any_done=True, auto_cast_to_device=cast,
                callback=callback,
            )  # fmt: skip
            nxt = td.get("next")
            if success_key not in nxt.keys(include_nested=True):
                raise ValueError(f"the env emits no {success_key!r}; cannot count successes.")
            result.successes.append(bool(nxt.get(success_key).any()))
            result.returns.append(float(nxt.get(reward_key).sum()))
            result.lengths.append(int(td.shape[-1]))
    result.success_rate = sum(result.successes) / episodes
    result.return_mean = sum(result.returns) / episodes
    return result
