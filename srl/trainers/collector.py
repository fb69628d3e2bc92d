"""The offline "collector" that lets TorchRL's ``Trainer`` drive dataset-only training.

``Trainer`` iterates a collector and runs ``optim_steps_per_batch`` updates per batch.
Offline there is nothing to collect: :class:`OfflineCollector` yields one empty one-frame
batch per update, so ``total_frames`` counts updates, and the real batches come from the
dataset in a ``process_optim_batch`` hook (see ``../shared/notes/torchrl.md``).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from tensordict import TensorDict


class OfflineCollector:
    """Yields ``total_steps`` empty batches of one frame; remembers how many it gave.

    Its state is the number of batches already yielded, so a trainer restored from a
    checkpoint resumes at the next update rather than from the start.

    Args:
        total_steps: updates in the whole run.

    Examples:
        >>> collector = OfflineCollector(3)
        >>> collector.load_state_dict({"step": 1})
        >>> [b.batch_size for b in collector]
        [torch.Size([1]), torch.Size([1])]
    """

    init_random_frames = 0

    def __init__(self, total_steps: int) -> None:
        if total_steps < 1:
            raise ValueError(f"total_steps must be >= 1, got {total_steps}.")
        self.total_steps = total_steps
        self.step = 0

    def __iter__(self) -> Iterator[TensorDict]:
        while self.step < self.total_steps:
            self.step += 1
            yield TensorDict(batch_size=[1])

    def shutdown(self) -> None:
        pass

    def state_dict(self) -> dict[str, Any]:
        return {"step": self.step}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.step = int(state_dict["step"])
