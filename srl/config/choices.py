"""Named options of the config schemas: string enums that Hydra checks at composition.

A field typed with one of these takes exactly its values (``agent.loss.weight=softmax`` fails
while the config composes, naming the key and the allowed values), compares equal to the
plain string and prints as it (``f"{cfg.weight}"`` is ``"exp"``), so code reads it as a str.
"""

from __future__ import annotations

import dataclasses
import enum
import typing
from collections.abc import Iterable
from typing import Literal, get_args

__all__ = ["Choice", "check_choice", "check_positive", "choice", "enum_schema"]


class Choice(str, enum.Enum):
    """A named option: a ``str`` whose value is one of its enum's members."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


def choice(name: str, values: Iterable[str]) -> type[Choice]:
    """A :class:`Choice` enum named ``name`` whose members are ``values``, in order.

    It lives in this module under ``name`` (one name, one set of values), so that configs
    holding its members pickle: Hydra's launchers send composed configs to their workers.

    Examples:
        >>> Precision = choice("Precision", ("fp32", "bf16", "auto"))
        >>> Precision("bf16") == "bf16", f"{Precision.fp32}", [str(p) for p in Precision]
        (True, 'fp32', ['fp32', 'bf16', 'auto'])
        >>> import pickle
        >>> pickle.loads(pickle.dumps(Precision.bf16)) is Precision.bf16
        True
    """
    values = tuple(values)
    known = globals().get(name)
    if isinstance(known, type) and issubclass(known, Choice):
        if tuple(m.value for m in known) != values:
            raise ValueError(
                f"choice {name!r} exists with other values: {[m.value for m in known]}."
            )
        return known
    enum_type = Choice(name, {value: value for value in values}, module=__name__, qualname=name)
    globals()[name] = enum_type
    return enum_type


def check_choice(key: str, value, allowed: Iterable[str]) -> None:
    """Raises ``ValueError`` naming ``key`` and ``allowed`` unless ``value`` is one of them."""
    allowed = tuple(str(a) for a in allowed)
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}.")


def check_positive(key: str, value: int | float, low: int | float = 1) -> None:
    """Raises ``ValueError`` naming ``key`` unless ``value >= low``."""
    if value < low:
        raise ValueError(f"{key} must be >= {low}, got {value}.")


def enum_schema(config: type, *, key: str, name: str | None = None) -> type:
    """A component's options dataclass as a Hydra schema: a subclass of ``config`` whose
    ``Literal`` fields are :class:`Choice` enums of the same values.

    The packages below :mod:`srl.config` type their named options as ``Literal`` (which
    OmegaConf cannot read); this is the one place they become enums. Composing then checks
    each named option (``agent.loss.weight=softmax`` fails naming ``agent.loss.weight``),
    and ``config``'s own checks run on instantiation (naming their keys under ``key``
    where ``config`` reads ``_config_key``). Fields, defaults and checks stay ``config``'s:
    an instance is a ``config``, so the component takes it as it is.

    Examples:
        >>> from srl.objectives import CRRConfig
        >>> schema = enum_schema(CRRConfig, key="agent.loss")
        >>> options = schema(weight="binary")
        >>> isinstance(options, CRRConfig), f"{schema().weight}", options.num_action_samples
        (True, 'exp', 4)
        >>> schema(beta=0.0)
        Traceback (most recent call last):
        ...
        ValueError: agent.loss.beta must be > 0, got 0.0.
    """
    hints = typing.get_type_hints(config)
    fields = []
    for f in dataclasses.fields(config):
        if typing.get_origin(hints[f.name]) is Literal:
            field_name = "".join(part.title() for part in f.name.split("_"))
            values = choice(f"{config.__name__}{field_name}", get_args(hints[f.name]))
            fields.append((f.name, values, dataclasses.field(default=values(f.default))))
    schema = dataclasses.make_dataclass(
        name or f"{config.__name__}Schema",
        fields,
        bases=(config,),
        namespace={
            "_config_key": key,
            "__doc__": f":class:`{config.__module__}.{config.__name__}` as the Hydra schema "
            f"of ``{key}`` (its named options as enums).",
        },
    )
    schema.__module__ = __name__
    globals()[schema.__name__] = schema  # importable by name: instances pickle
    return schema
