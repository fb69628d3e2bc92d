"""The scripted-expert interface: a phased controller that reads privileged simulator state."""

from __future__ import annotations

import numpy as np
from dm_control import composer

from srl.envs.control import CartesianController

# Finger velocity commands; positive closes.
FINGERS_OPEN, FINGERS_CLOSE = -5.0, 5.0


class Expert:
    """A scripted controller emitting the env's own 9-D joint-velocity actions.

    Subclasses implement ``act`` as a state machine over ``self.phase``; ``act`` is called
    once per control step and returns the clean (noise-free) action. Call ``reset`` after
    every environment reset.
    """

    def __init__(self, env: composer.Environment) -> None:
        self.env, self.task = env, env.task
        self.ctl = CartesianController(env)
        self.phase, self.t, self.t_phase = "approach", 0, 0

    def reset(self) -> None:
        self.ctl.refresh()
        self.phase, self.t, self.t_phase = "approach", 0, 0

    def set_phase(self, phase: str) -> None:
        self.phase, self.t_phase = phase, 0

    def act(self) -> np.ndarray:
        raise NotImplementedError

    def finish(self, dq: np.ndarray, fingers: float | np.ndarray) -> np.ndarray:
        """Assembles arm and finger commands into a (9,) action within bounds."""
        action = np.concatenate([dq, np.broadcast_to(fingers, (3,))])
        self.t += 1
        self.t_phase += 1
        return np.clip(action, self.ctl.low, self.ctl.high)

    def finger_q(self) -> np.ndarray:
        return self.env.physics.bind(self.task.hand.joints).qpos

    def finger_qvel(self) -> np.ndarray:
        return self.env.physics.bind(self.task.hand.joints).qvel
