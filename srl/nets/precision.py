"""The arithmetic a network runs in: float32, or bfloat16 autocast with float32 outputs.

One mechanism for every net of an agent (the conv trunk, the encoders' MLPs, the actor, the
critic): :func:`autocast` is the context a net's forward runs under, and the net casts what
it returns back to float32, so that log-probabilities, softmaxes, the losses' reductions,
the weights (the optimiser's master copy) and their gradients all stay float32. Only the
matmuls and convs (and what autocast's CPU policy lowers with them) run in bfloat16: on a
CPU with AMX its peak is about 7x the float32 peak (docs/results/speed.md). On a CPU without
native bfloat16 arithmetic (no AMX, no AVX512-BF16: e.g. an AVX2-only x86) it is emulated and
many times slower than float32: ``"auto"`` (:func:`resolve_precision`, the ``cpu`` scale's
``train.precision``) takes bfloat16 only where the device has it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from typing import Literal, get_args

import torch
from torch import Tensor, nn

#: ``fp32``: float32 throughout; ``bf16``: the net's body under ``torch.autocast`` in bfloat16.
Precision = Literal["fp32", "bf16"]
PRECISIONS: tuple[str, ...] = get_args(Precision)
#: What a run's config may ask for: a precision, or ``auto`` (:func:`resolve_precision`).
PrecisionChoice = Literal["fp32", "bf16", "auto"]
PRECISION_CHOICES: tuple[str, ...] = get_args(PrecisionChoice)

__all__ = [
    "PRECISIONS",
    "PRECISION_CHOICES",
    "Precision",
    "PrecisionChoice",
    "PrecisionMLP",
    "autocast",
    "check_precision",
    "native_bf16",
    "native_precision",
    "net_precision",
    "precision_of",
    "resolve_precision",
]


def check_precision(precision: str) -> str:
    """Returns ``precision`` if it is one of :data:`PRECISIONS`, else raises ``ValueError``."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}.")
    return precision


def native_bf16(device: str | torch.device = "cpu") -> bool:
    """Whether ``device`` runs bfloat16 matmuls natively: a CUDA GPU that supports bfloat16,
    or a CPU with AMX tiles or AVX512-BF16 (elsewhere oneDNN emulates them, slower than
    float32)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())
    return False


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> Precision:
    """``precision`` as the nets run it on ``device``: ``"auto"`` is ``"bf16"`` where the
    device has native bfloat16 (:func:`native_bf16`), else ``"fp32"``; ``"fp32"`` and
    ``"bf16"`` are kept as asked.

    Raises:
        ValueError: ``precision`` is none of :data:`PRECISION_CHOICES`.

    Examples:
        >>> resolve_precision("fp32"), resolve_precision("bf16")
        ('fp32', 'bf16')
        >>> resolve_precision("auto") == ("bf16" if native_bf16("cpu") else "fp32")
        True
    """
    if precision == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    return check_precision(precision)


def autocast(precision: str, device_type: str) -> contextlib.AbstractContextManager:
    """The context a net's body runs under: bfloat16 autocast for ``"bf16"``; for ``"fp32"``
    nothing (a caller's own autocast stays in force).

    Examples:
        >>> with autocast("bf16", "cpu"):
        ...     torch.mm(torch.ones(2, 2), torch.ones(2, 2)).dtype
        torch.bfloat16
        >>> with autocast("fp32", "cpu"):
        ...     torch.mm(torch.ones(2, 2), torch.ones(2, 2)).dtype
        torch.float32
    """
    if precision == "bf16":
        return torch.autocast(device_type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


class PrecisionMLP(nn.Sequential):
    """An ``nn.Sequential`` whose forward runs in ``precision`` and returns float32.

    Its ``state_dict`` is a plain ``nn.Sequential``'s (``0.weight``, ...): weights stay
    float32 whatever the precision, so a checkpoint loads into either.

    Args:
        *layers: the layers, as for ``nn.Sequential``.
        precision: ``"fp32"`` or ``"bf16"``.

    Examples:
        >>> net = PrecisionMLP(nn.Linear(3, 4), nn.ReLU(), nn.Linear(4, 2), precision="bf16")
        >>> out = net(torch.ones(5, 3))
        >>> out.dtype, net[0].weight.dtype
        (torch.float32, torch.float32)
    """

    def __init__(self, *layers: nn.Module, precision: Precision = "fp32") -> None:
        super().__init__(*layers)
        self.precision = check_precision(precision)

    def forward(self, x: Tensor) -> Tensor:
        if self.precision == "fp32":
            return super().forward(x)
        with autocast(self.precision, x.device.type):
            out = super().forward(x)
        return out.float()

    def extra_repr(self) -> str:
        return f"precision={self.precision}"


def _nets(modules: Iterable[nn.Module]) -> list[nn.Module]:
    """Every srl net inside ``modules``: each submodule whose ``precision`` is one of
    :data:`PRECISIONS`."""
    return [
        m for module in modules for m in module.modules()
        if isinstance(getattr(m, "precision", None), str) and m.precision in PRECISIONS
    ]  # fmt: skip


def net_precision(module: nn.Module) -> Precision | None:
    """The arithmetic ``module``'s srl nets run in: ``"bf16"`` where any of them does,
    ``"fp32"`` where all run in float32, ``None`` for a module that holds no net (SQIL's
    labels, OT's rewards, the constant reward). What a reward's ``metrics.json`` records.

    Examples:
        >>> net_precision(nn.Sequential(PrecisionMLP(nn.Linear(2, 2), precision="bf16")))
        'bf16'
        >>> net_precision(PrecisionMLP(nn.Linear(2, 2))), net_precision(nn.Identity())
        ('fp32', None)
    """
    nets = _nets([module])
    if not nets:
        return None
    return "bf16" if any(m.precision == "bf16" for m in nets) else "fp32"


def native_precision(module: nn.Module, device: str | torch.device = "cpu") -> bool:
    """Makes ``module``'s bf16 nets run in fp32 where ``device`` has no native bfloat16
    (:func:`native_bf16`), as ``auto`` would have chosen there: a net trained in bf16 on
    one machine and loaded on one where bf16 is emulated (many times slower than fp32)
    then scores at fp32's speed, its float32 weights unchanged. Returns whether any net
    changed; elsewhere ``module`` is left as it is.

    Examples:
        >>> net = PrecisionMLP(nn.Linear(2, 2), precision="bf16")
        >>> native_precision(net, "cpu") == (not native_bf16("cpu"))
        True
        >>> net.precision == ("bf16" if native_bf16("cpu") else "fp32")
        True
    """
    if native_bf16(device):
        return False
    changed = [m for m in _nets([module]) if m.precision == "bf16"]
    for m in changed:
        m.precision = "fp32"
    return bool(changed)


@contextlib.contextmanager
def precision_of(modules: Iterable[nn.Module], precision: Precision) -> Iterator[None]:
    """Runs every srl net inside ``modules`` (each submodule with a ``precision``) in
    ``precision`` for the ``with`` block, then restores their own.

    The policies act through it in float32: a batch of one state gains nothing from bf16
    (an actor's step took twice as long under autocast here), and the weights are float32
    whatever the training precision.

    Examples:
        >>> net = PrecisionMLP(nn.Linear(2, 2), precision="bf16")
        >>> with precision_of([net], "fp32"):
        ...     net.precision
        'fp32'
        >>> net.precision
        'bf16'
    """
    check_precision(precision)
    nets = _nets(modules)
    saved = [m.precision for m in nets]
    for m in nets:
        m.precision = precision
    try:
        yield
    finally:
        for m, value in zip(nets, saved):
            m.precision = value
