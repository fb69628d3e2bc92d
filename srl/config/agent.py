"""The ``agent`` group's schema: the offline learner, its nets, optimiser and policy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, get_args

from srl.config.choices import check_positive, choice
from srl.nets.encoders import ConvPrecision

__all__ = ["AgentConfig", "AgentName", "LrSchedule"]

AgentName = choice("AgentName", ("crr", "bc", "d4pg"))
LrSchedule = choice("LrSchedule", ("constant", "cosine"))
Weight = choice("Weight", ("exp", "binary", "bc"))
Advantage = choice("Advantage", ("mean", "max"))
AdvantageQ = choice("AdvantageQ", ("critic", "return"))
EnsembleReduce = choice("EnsembleReduce", ("min", "mean"))
EncoderUpdate = choice("EncoderUpdate", ("critic", "actor", "both"))
CriticHead = choice("CriticHead", ("scalar", "categorical"))
TargetUpdate = choice("TargetUpdate", ("soft", "hard"))
PolicyKind = choice("PolicyKind", ("actor", "cwp"))
Precision = choice("Precision", get_args(ConvPrecision))


@dataclass
class AgentConfig:
    """``agent``: the offline learner (:mod:`srl.objectives`), its nets, optimiser and policy.

    CRR's options (``weight`` .. ``encoder_update``) are :class:`srl.objectives.CRRConfig`'s;
    D4PG reads the critic and ensemble ones; BC only the actor's and the optimiser's.
    """

    name: AgentName = AgentName.crr
    weight: Weight = Weight.exp  # CRR's f: exp | binary | bc
    advantage: Advantage = Advantage.mean
    advantage_q: AdvantageQ = AdvantageQ.critic  # A's first term: Q(s, a) | the return-to-go
    beta: float = 1.0
    max_weight: float = 20.0
    num_action_samples: int = 4
    num_qvalue_nets: int = 1
    target_ensemble: EnsembleReduce = EnsembleReduce.min
    encoder_update: EncoderUpdate = EncoderUpdate.critic
    return_weight: float = 0.0  # share of the logged return-to-go in the critic target (0: TD)
    critic: CriticHead = CriticHead.scalar  # scalar (MSE) | categorical (C51)
    num_atoms: int = 51  # categorical critic: atoms of the support
    v_min: float = 0.0  # categorical critic: lowest atom
    v_max: float = 25.0  # categorical critic: highest atom
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])  # actor and critic MLPs
    # None: tanh-Gaussian with learned σ; a float: fixed-σ Gaussian (BC with it is MSE)
    actor_std: Optional[float] = None  # noqa: UP045
    hand_frame: bool = True  # features: append the object terms in the hand's frame
    pixel_precision: Precision = Precision.fp32  # pixels: the conv trunk's arithmetic
    lr: float = 3e-4  # Adam's learning rate
    lr_schedule: LrSchedule = LrSchedule.constant  # constant | cosine (to 0 over train.steps)
    clip_norm: Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    target_update: TargetUpdate = TargetUpdate.soft
    tau: float = 0.005  # soft target update rate
    hard_interval: int = 100  # hard updates: copy every hard_interval + 1 updates
    policy: PolicyKind = PolicyKind.actor  # what acts in evaluation: actor (its mode) | cwp
    cwp_samples: int = 4  # policy=cwp: actor samples ranked by Q

    @property
    def reads_reward(self) -> bool:
        """Whether training reads ``("next", "reward")`` (BC does not: it needs no relabelling)."""
        return self.name != "bc"

    def __post_init__(self) -> None:
        for key in ("num_action_samples", "num_qvalue_nets", "num_atoms", "hard_interval"):
            check_positive(f"agent.{key}", getattr(self, key))
        check_positive("agent.cwp_samples", self.cwp_samples)
        if not 0.0 <= self.return_weight <= 1.0:
            raise ValueError(f"agent.return_weight must be in [0, 1], got {self.return_weight}.")
        if self.actor_std is not None and not self.actor_std > 0:
            raise ValueError(f"agent.actor_std must be > 0 or null, got {self.actor_std}.")
        for key in ("beta", "max_weight", "lr", "tau"):
            if not getattr(self, key) > 0:
                raise ValueError(f"agent.{key} must be > 0, got {getattr(self, key)}.")
        if not self.v_min < self.v_max:
            raise ValueError(f"agent.v_min must be < agent.v_max, got {self.v_min}, {self.v_max}.")
        if self.policy == "cwp" and self.name != "crr":
            raise ValueError(f"agent.policy='cwp' needs agent.name='crr', got {str(self.name)!r}.")
