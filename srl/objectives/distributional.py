"""The categorical (C51) projection used by the distributional critic's TD target."""

from __future__ import annotations

from torch import Tensor


def categorical_projection(
    probs: Tensor, reward: Tensor, discount: Tensor, support: Tensor
) -> Tensor:
    r"""Projects the distribution of ``reward + discount · Z`` back onto ``support``.

    C51's projection (Bellemare et al. 2017, Algorithm 1), written as a triangular
    kernel so atoms landing exactly on a support point need no special case: each
    shifted atom :math:`t_j = \mathrm{clip}(r + d\,z_j, v_{min}, v_{max})` gives its
    mass :math:`p_j` to the two nearest atoms in proportion to closeness,

    .. math::

        m_i = \sum_j p_j \, \max\bigl(0,\; 1 - |t_j - z_i| / \Delta z\bigr).

    Args:
        probs: next-state atom probabilities, ``(*batch, N)``.
        reward: ``(*batch, 1)``.
        discount: ``γ^n · (1 - terminated)``, ``(*batch, 1)``.
        support: evenly spaced atoms ``z``, ``(N,)``.

    Returns:
        The projected probabilities, ``(*batch, N)``; each row sums to one.

    Examples:
        >>> import torch
        >>> support = torch.tensor([0.0, 1.0, 2.0])
        >>> probs = torch.tensor([[0.2, 0.5, 0.3]])
        >>> categorical_projection(probs, torch.tensor([[0.5]]), torch.tensor([[0.5]]), support)
        tensor([[0.1000, 0.7500, 0.1500]])
    """
    delta = support[1] - support[0]
    shifted = (reward + discount * support).clamp(support[0], support[-1])  # (*batch, N_j)
    # (*batch, 1, N_j) - (N_i, 1) -> (*batch, N_i, N_j)
    distance = (shifted.unsqueeze(-2) - support.unsqueeze(-1)).abs()
    weights = (1.0 - distance / delta).clamp(min=0.0)
    return (weights * probs.unsqueeze(-2)).sum(dim=-1)  # (*batch, N_i, N_j) -> (*batch, N_i)


def categorical_point_mass(value: Tensor, support: Tensor) -> Tensor:
    r"""The projection of a point mass at ``value`` onto ``support``: what
    :func:`categorical_projection` gives for any ``probs`` with ``reward = value`` and
    ``discount = 0`` (every shifted atom lands on ``value``), computed without the
    ``(N, N)`` kernel: :math:`m_i = \max(0, 1 - |\mathrm{clip}(v) - z_i| / \Delta z)`.

    Args:
        value: ``(*batch, 1)``.
        support: evenly spaced atoms ``z``, ``(N,)``.

    Returns:
        ``(*batch, N)`` probabilities (two neighbouring atoms share the mass).

    Examples:
        >>> import torch
        >>> support = torch.tensor([0.0, 1.0, 2.0])
        >>> categorical_point_mass(torch.tensor([[1.25], [5.0]]), support)
        tensor([[0.0000, 0.7500, 0.2500],
                [0.0000, 0.0000, 1.0000]])
    """
    delta = support[1] - support[0]
    clipped = value.clamp(support[0], support[-1])  # (*batch, 1)
    return (1.0 - (clipped - support).abs() / delta).clamp(min=0.0)  # (*batch, N)
