"""Named options of the config schemas: string enums that Hydra checks at composition.

A field typed with one of these takes exactly its values (``agent.loss.weight=softmax`` fails
while the config composes, naming the key and the allowed values), compares equal to the
plain string and prints as it (``f"{cfg.weight}"`` is ``"exp"``), so code reads it as a str.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable

__all__ = ["Choice", "check_choice", "check_positive", "choice"]


class Choice(str, enum.Enum):
    """A named option: a ``str`` whose value is one of its enum's members."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


def choice(name: str, values: Iterable[str]) -> type[Choice]:
    """A :class:`Choice` enum named ``name`` whose members are ``values``, in order.

    Examples:
        >>> Precision = choice("Precision", ("fp32", "bf16"))
        >>> Precision("bf16") == "bf16", f"{Precision.fp32}", [str(p) for p in Precision]
        (True, 'fp32', ['fp32', 'bf16'])
    """
    return Choice(name, {value: value for value in values})


def check_choice(key: str, value, allowed: Iterable[str]) -> None:
    """Raises ``ValueError`` naming ``key`` and ``allowed`` unless ``value`` is one of them."""
    allowed = tuple(str(a) for a in allowed)
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}.")


def check_positive(key: str, value: int | float, low: int | float = 1) -> None:
    """Raises ``ValueError`` naming ``key`` unless ``value >= low``."""
    if value < low:
        raise ValueError(f"{key} must be >= {low}, got {value}.")
