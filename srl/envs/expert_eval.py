"""Success rate of the scripted experts, the table the docs publish."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import torch

from srl.envs.jaco_env import make_env
from srl.envs.policies import ExpertPolicy


@dataclass
class ExpertResult:
    """Outcome of ``episodes`` expert episodes on one task."""

    task: str
    episodes: int
    noise: float
    solved: int
    success_rate: float
    mean_solve_step: float | None
    steps_per_second: float
    solve_steps: list[int | None]

    def as_dict(self) -> dict:
        return asdict(self)


def evaluate_expert(
    task: str, *, episodes: int = 50, noise: float = 0.0, seed: int = 0, obs: str = "features",
    **env_kwargs,
) -> ExpertResult:  # fmt: skip
    """Runs the expert for ``episodes`` full episodes and counts how many are solved."""
    env = make_env(task, obs=obs, seed=seed, expert=True, **env_kwargs)
    policy = ExpertPolicy(env.action_spec, noise=noise, seed=seed)
    solve_steps: list[int | None] = []
    steps, start = 0, time.perf_counter()
    with torch.no_grad():
        for _ in range(episodes):
            env.rollout(env.tracker.max_steps, policy)
            steps += env.tracker.step
            solve_steps.append(env.tracker.solved_at)
    elapsed = time.perf_counter() - start
    env.close()
    solved = [s for s in solve_steps if s is not None]
    return ExpertResult(
        task=task,
        episodes=episodes,
        noise=noise,
        solved=len(solved),
        success_rate=len(solved) / episodes,
        mean_solve_step=sum(solved) / len(solved) if solved else None,
        steps_per_second=steps / elapsed,
        solve_steps=solve_steps,
    )
