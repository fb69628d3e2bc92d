"""The multilayer perceptron every head and embedding in srl is built from.

One builder, so that actor, critic and encoder heads share the same layer order
(Linear, optional LayerNorm, activation) and the same initialisation.
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn

from srl.nets.precision import Precision, PrecisionMLP


def make_mlp(
    in_features: int,
    out_features: int,
    *,
    hidden_dims: Sequence[int] = (256, 256),
    layer_norm: bool = False,
    activation: type[nn.Module] = nn.ReLU,
    output_activation: type[nn.Module] | None = None,
    precision: Precision = "fp32",
) -> PrecisionMLP:
    """Builds ``Linear -> [LayerNorm] -> activation`` blocks and a final ``Linear``.

    Args:
        in_features: size of the input's last dimension.
        out_features: size of the output's last dimension.
        hidden_dims: width of each hidden layer; ``()`` gives a single ``Linear``.
        layer_norm: add a ``LayerNorm`` after each hidden ``Linear``, before the
            activation (as in DrQ-v2's and REDQ's critics; it keeps Q targets from
            drifting in offline training).
        activation: hidden activation class.
        output_activation: optional activation class after the last ``Linear``.
        precision: ``"bf16"`` runs the layers under bfloat16 autocast and returns float32
            (:class:`~srl.nets.precision.PrecisionMLP`); weights stay float32.

    Returns:
        An ``nn.Sequential`` (a :class:`~srl.nets.precision.PrecisionMLP`) mapping
        ``(..., in_features)`` to ``(..., out_features)``.

    Examples:
        >>> import torch
        >>> net = make_mlp(4, 2, hidden_dims=(8,), layer_norm=True)
        >>> net(torch.zeros(3, 5, 4)).shape
        torch.Size([3, 5, 2])
    """
    layers: list[nn.Module] = []
    width = in_features
    for hidden in hidden_dims:
        layers.append(nn.Linear(width, hidden))
        if layer_norm:
            layers.append(nn.LayerNorm(hidden))
        layers.append(activation())
        width = hidden
    layers.append(nn.Linear(width, out_features))
    if output_activation is not None:
        layers.append(output_activation())
    return PrecisionMLP(*layers, precision=precision)
