"""evaluate() counts solved episodes and sums returns, on a scripted env."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.data import Categorical as CategoricalSpec
from torchrl.envs import EnvBase

from srl.evaluation import evaluate


class ScriptedEnv(EnvBase):
    """Episode i lasts ``lengths[i]`` steps, is solved from step ``solve_at[i]`` (or never),
    and pays reward 1 on each solved step."""

    def __init__(self, lengths, solve_at) -> None:
        super().__init__(batch_size=torch.Size([]))
        self.lengths, self.solve_at = list(lengths), list(solve_at)
        self.episode, self.t = -1, 0
        self.observation_spec = Composite(
            observation=Unbounded((1,)), solved=CategoricalSpec(2, (1,), dtype=torch.bool)
        )
        self.action_spec = Bounded(-1.0, 1.0, (1,))
        self.reward_spec = Unbounded((1,))

    def _obs(self, solved: bool) -> TensorDict:
        return TensorDict(
            observation=torch.tensor([float(self.t)]), solved=torch.tensor([solved]), batch_size=[]
        )

    def _reset(self, tensordict=None):
        self.episode += 1
        self.t = 0
        td = self._obs(False)
        td.set("done", torch.tensor([False]))
        td.set("terminated", torch.tensor([False]))
        return td

    def _step(self, tensordict):
        self.t += 1
        at = self.solve_at[self.episode]
        solved = at is not None and self.t >= at
        done = self.t >= self.lengths[self.episode]
        td = self._obs(solved)
        td.set("reward", torch.tensor([float(solved)]))
        td.set("done", torch.tensor([done]))
        td.set("terminated", torch.tensor([done]))
        return td

    def _set_seed(self, seed):
        return seed


def zero_policy(td):
    td.set("action", torch.zeros(1))
    return td


def test_counts_successes_and_returns():
    env = ScriptedEnv(lengths=[5, 4, 6, 3], solve_at=[3, None, 6, None])
    result = evaluate(zero_policy, env, 4)
    assert result.successes == [True, False, True, False]
    assert result.success_rate == 0.5
    assert result.returns == [3.0, 0.0, 1.0, 0.0]  # solved on steps 3-5, then step 6 only
    assert result.return_mean == pytest.approx(1.0)
    assert result.lengths == [5, 4, 6, 3]


def test_max_steps_caps_an_episode_before_its_success():
    env = ScriptedEnv(lengths=[10], solve_at=[8])
    result = evaluate(zero_policy, env, 1, max_steps=5)
    assert result.successes == [False] and result.lengths == [5]


def test_rejects_bad_requests():
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        evaluate(zero_policy, ScriptedEnv([1], [None]), 0)
    with pytest.raises(ValueError, match="emits no 'success'"):
        evaluate(zero_policy, ScriptedEnv([2], [None]), 1, success_key="success")
