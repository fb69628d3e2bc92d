"""The policy: a Gaussian over actions within the env's bounds.

Two forms, both from ``make_actor``:

* ``std=None`` (default): a tanh-squashed Gaussian with a learned ``σ``
  (:class:`ClampedTanhNormal`), as in SAC and the CRR paper;
* ``std=σ``: a Gaussian with a fixed ``σ`` (a fraction of each action's half range)
  around a tanh-bounded mean (:class:`BoundedMeanNormal`). Its log-likelihood is
  ``-‖a - μ(s)‖² / 2σ²`` up to a constant, so BC with it is MSE regression and CRR's
  policy loss is an advantage-weighted MSE. On this project's Jaco data MSE BC imitates
  much better than tanh-Gaussian NLL (docs/results/training.md). Departure from CRR: Wang et
  al.'s policy learns its ``σ`` (``agent=crr``); ``agent=crr_mc`` and ``agent=bc`` fix it.

``make_actor`` returns a TorchRL ``ProbabilisticActor``, so losses read
``actor.get_dist(td)`` and acting uses TorchRL's exploration types.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.distributions as D
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor, TanhNormal

from srl.nets.encoders import EMBEDDING_KEY
from srl.nets.mlp import make_mlp
from srl.nets.precision import Precision


class ClampedTanhNormal(TanhNormal):
    """``TanhNormal`` whose ``log_prob`` first moves actions ``eps`` inside the bounds.

    Logged actions often sit exactly on a bound (scripted experts clip their
    commands), where ``atanh`` diverges: TorchRL's safe tanh keeps the value finite
    but around -60 to -160 nats per dimension, which swamps a weighted-likelihood
    loss. Clamping to ``[low + eps·h, high - eps·h]``, ``h = (high - low) / 2``,
    caps the pre-tanh value at ``atanh(1 - eps)`` (3.8 for ``eps = 1e-3``).
    Sampling is unchanged.

    Args:
        loc: pre-tanh mean.
        scale: pre-tanh standard deviation.
        low: lower action bound.
        high: upper action bound.
        eps: the margin, as a fraction of the half range.
        **kwargs: passed to :class:`~torchrl.modules.TanhNormal`.
    """

    def __init__(
        self,
        loc: Tensor,
        scale: Tensor,
        *,
        low: Tensor | float = -1.0,
        high: Tensor | float = 1.0,
        eps: float = 1e-3,
        **kwargs,
    ) -> None:
        self.eps = eps
        super().__init__(loc, scale, low=low, high=high, **kwargs)

    def log_prob(self, value: Tensor) -> Tensor:
        margin = self.eps * (self.high - self.low) / 2
        value = torch.clamp(value, self.low + margin, self.high - margin)
        return super().log_prob(value)


class BoundedMeanNormal(D.Independent):
    """A diagonal Gaussian around a mean inside the bounds; samples are clipped to them.

    ``log_prob`` is the Gaussian's (no correction for the clipping: logged actions lie
    inside the bounds); ``deterministic_sample`` and ``mode`` are the mean.

    Args:
        loc: the mean, inside ``[low, high]``.
        scale: the standard deviation.
        low: lower action bound.
        high: upper action bound.
    """

    def __init__(self, loc: Tensor, scale: Tensor, *, low: Tensor, high: Tensor) -> None:
        self.low, self.high = low.to(loc), high.to(loc)
        super().__init__(D.Normal(loc, scale, validate_args=False), 1, validate_args=False)

    @property
    def deterministic_sample(self) -> Tensor:
        return self.base_dist.loc

    @property
    def mode(self) -> Tensor:
        return self.base_dist.loc

    def sample(self, sample_shape: torch.Size = torch.Size()) -> Tensor:  # noqa: B008
        return super().sample(sample_shape).clamp(self.low, self.high)

    def rsample(self, sample_shape: torch.Size = torch.Size()) -> Tensor:  # noqa: B008
        return super().rsample(sample_shape).clamp(self.low, self.high)


class FixedStdHead(nn.Module):
    """MLP from the concatenated inputs to a bounded mean and a fixed standard deviation.

    ``loc = low + (high - low)·(tanh(net(x)) + 1)/2`` and ``scale = std·(high - low)/2``.

    Args:
        in_dim: total size of the inputs.
        low: lower action bounds, ``(A,)``.
        high: upper action bounds, ``(A,)``.
        std: ``σ`` as a fraction of each action's half range.
        hidden_dims: MLP hidden widths.
        layer_norm: LayerNorm in the MLP.
        precision: the MLP's arithmetic (:mod:`srl.nets.precision`).
    """

    def __init__(
        self,
        in_dim: int,
        low: Tensor,
        high: Tensor,
        *,
        std: float,
        hidden_dims: Sequence[int] = (256, 256),
        layer_norm: bool = False,
        precision: Precision = "fp32",
    ) -> None:
        super().__init__()
        if not std > 0:
            raise ValueError(f"std must be > 0, got {std}.")
        self.net = make_mlp(
            in_dim, low.shape[0], hidden_dims=hidden_dims, layer_norm=layer_norm,
            precision=precision,
        )  # fmt: skip
        self.register_buffer("low", low.clone())
        self.register_buffer("half_range", (high - low) / 2)
        self.std = std

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Maps inputs of leading shape ``batch`` to ``loc``, ``scale``, each ``(*batch, A)``."""
        loc = self.low + self.half_range * (torch.tanh(self.net(torch.cat(inputs, dim=-1))) + 1.0)
        return loc, (self.std * self.half_range).expand_as(loc)


class TanhGaussianHead(nn.Module):
    """MLP from the concatenated inputs to the pre-tanh mean and standard deviation.

    ``log σ`` is squashed smoothly into ``[log_std_min, log_std_max]`` (as in DrQ and
    SAC-AE) so that maximising a likelihood cannot collapse σ to zero.

    Args:
        in_dim: total size of the inputs.
        action_dim: action size.
        hidden_dims: MLP hidden widths.
        layer_norm: LayerNorm in the MLP.
        log_std_min: lower bound of ``log σ``.
        log_std_max: upper bound of ``log σ``.
        precision: the MLP's arithmetic (:mod:`srl.nets.precision`).

    Examples:
        >>> head = TanhGaussianHead(6, 9, hidden_dims=(16,))
        >>> loc, scale = head(torch.zeros(2, 6))
        >>> loc.shape, bool((scale > 0).all())
        (torch.Size([2, 9]), True)
    """

    def __init__(
        self,
        in_dim: int,
        action_dim: int,
        *,
        hidden_dims: Sequence[int] = (256, 256),
        layer_norm: bool = False,
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        precision: Precision = "fp32",
    ) -> None:
        super().__init__()
        if not log_std_min < log_std_max:
            raise ValueError(
                f"log_std_min must be < log_std_max, got {log_std_min} and {log_std_max}."
            )
        self.net = make_mlp(
            in_dim, 2 * action_dim, hidden_dims=hidden_dims, layer_norm=layer_norm,
            precision=precision,
        )  # fmt: skip
        self.log_std_min = log_std_min
        self.log_std_max = log_std_max

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Maps inputs of leading shape ``batch`` to ``loc``, ``scale``, each ``(*batch, A)``."""
        loc, log_std = self.net(torch.cat(inputs, dim=-1)).chunk(2, dim=-1)
        span = self.log_std_max - self.log_std_min
        log_std = self.log_std_min + 0.5 * span * (torch.tanh(log_std) + 1.0)
        return loc, log_std.exp()


def make_actor(
    in_dim: int,
    action_low: Tensor,
    action_high: Tensor,
    *,
    in_keys: Sequence[NestedKey] = (EMBEDDING_KEY,),
    action_key: NestedKey = "action",
    hidden_dims: Sequence[int] = (256, 256),
    layer_norm: bool = False,
    log_std_min: float = -5.0,
    log_std_max: float = 2.0,
    action_eps: float = 1e-3,
    std: float | None = None,
    precision: Precision = "fp32",
) -> ProbabilisticActor:
    """A Gaussian ``ProbabilisticActor`` whose actions lie in ``[action_low, action_high]``.

    Args:
        in_dim: total size of the ``in_keys`` entries (the encoder's ``out_dim``).
        action_low: lower bounds, shape ``(action_dim,)`` (the env's ``action_spec.low``).
        action_high: upper bounds, same shape.
        in_keys: what the head reads (concatenated); the encoder's output by default.
        action_key: where sampled actions are written.
        hidden_dims: MLP hidden widths.
        layer_norm: LayerNorm in the MLP.
        log_std_min: lower bound of the pre-tanh ``log σ``.
        log_std_max: upper bound of the pre-tanh ``log σ``.
        action_eps: :class:`ClampedTanhNormal`'s margin for ``log_prob``.
        std: ``None`` for the tanh-Gaussian with learned ``σ``; a float for
            :class:`BoundedMeanNormal` with that fixed ``σ`` (fraction of the half range;
            the ``log_std_*`` and ``action_eps`` arguments are then unused).
        precision: the MLP's arithmetic (:mod:`srl.nets.precision`); ``loc`` and
            ``scale`` are float32 either way, and so is ``log_prob``.

    Returns:
        The actor. ``actor.get_dist(td)`` gives a :class:`ClampedTanhNormal` (or a
        :class:`BoundedMeanNormal`) with event shape ``(action_dim,)``; ``actor(td)``
        writes ``action_key`` (its deterministic sample ``low + (high - low)·(tanh(loc) +
        1)/2`` under TorchRL's default exploration type, a random one under
        ``ExplorationType.RANDOM``).

    Examples:
        >>> from tensordict import TensorDict
        >>> actor = make_actor(4, -torch.ones(9), 2 * torch.ones(9), hidden_dims=(8,))
        >>> td = actor(TensorDict(embedding=torch.zeros(3, 4), batch_size=[3]))
        >>> td["action"].shape
        torch.Size([3, 9])
    """
    low = torch.as_tensor(action_low, dtype=torch.float32)
    high = torch.as_tensor(action_high, dtype=torch.float32)
    if low.ndim != 1 or low.shape != high.shape or not bool((high > low).all()):
        raise ValueError(
            "action_low and action_high must be 1-D of the same shape with high > low, "
            f"got {tuple(low.shape)} and {tuple(high.shape)}."
        )
    if std is None:
        head: nn.Module = TanhGaussianHead(
            in_dim,
            low.shape[0],
            hidden_dims=hidden_dims,
            layer_norm=layer_norm,
            log_std_min=log_std_min,
            log_std_max=log_std_max,
            precision=precision,
        )
        dist_class, dist_kwargs = ClampedTanhNormal, {"low": low, "high": high, "eps": action_eps}
    else:
        head = FixedStdHead(
            in_dim, low, high, std=std, hidden_dims=hidden_dims, layer_norm=layer_norm,
            precision=precision,
        )  # fmt: skip
        dist_class, dist_kwargs = BoundedMeanNormal, {"low": low, "high": high}
    return ProbabilisticActor(
        TensorDictModule(head, in_keys=list(in_keys), out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        out_keys=[action_key],
        spec=Bounded(low, high, low.shape),
        distribution_class=dist_class,
        distribution_kwargs=dist_kwargs,
    )
