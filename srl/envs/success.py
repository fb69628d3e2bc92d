"""What counts as solved, and when an episode ends.

A success can flicker for a step (a brick sliding over a box wall, a banana rolling
across its base), so an episode counts as *solved* only once the state has been a success
for ``hold_steps`` consecutive control steps. It then terminates ``steps_after_success``
steps later, as in the paper, or is truncated at ``max_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class SuccessTracker:
    """Per-episode bookkeeping of success, solved and the two endings.

    Args:
        hold_steps: consecutive successful steps needed to count as solved (>= 1).
        steps_after_success: steps between being solved and termination (>= 0).
        max_steps: episode length cap; reaching it truncates (>= 1).
    """

    hold_steps: int = 5
    steps_after_success: int = 20
    max_steps: int = 400

    def __post_init__(self) -> None:
        for key, low in (("hold_steps", 1), ("steps_after_success", 0), ("max_steps", 1)):
            value = getattr(self, key)
            if not isinstance(value, int) or value < low:
                raise ValueError(f"{key} must be an integer >= {low}, got {value!r}.")
        self.reset()

    def reset(self) -> None:
        self.step = 0
        self.streak = 0
        self.solved_at: int | None = None

    @property
    def solved(self) -> bool:
        return self.solved_at is not None

    def update(self, success: bool) -> tuple[bool, bool]:
        """Records one control step's success; returns ``(terminated, truncated)``."""
        self.step += 1
        self.streak = self.streak + 1 if success else 0
        if self.solved_at is None and self.streak >= self.hold_steps:
            self.solved_at = self.step
        terminated = self.solved_at is not None and self.step - self.solved_at >= (
            self.steps_after_success
        )
        truncated = not terminated and self.step >= self.max_steps
        return terminated, truncated
