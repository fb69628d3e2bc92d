"""The ``agent`` group's schemas: the offline learner, its nets, optimiser and policy.

One schema per learner, picked by ``agent.name`` and registered for the YAML files as
``agent/schema_crr`` (``crr``, ``crr_mc``), ``agent/schema_d4pg`` and ``agent/schema_bc``.
Each nests the loss's own options under ``agent.loss`` (:class:`srl.objectives.CRRConfig`,
:class:`srl.objectives.D4PGConfig`: one source of truth per option), the nets under
``agent.model`` and the optimiser under ``agent.optim``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from srl.config.choices import check_choice, check_positive, choice, enum_schema
from srl.objectives import CRRConfig, D4PGConfig

__all__ = [
    "AGENT_SCHEMAS",
    "AgentConfig",
    "AgentName",
    "BCAgentConfig",
    "CRRAgentConfig",
    "CRRLossSchema",
    "CriticModelConfig",
    "D4PGAgentConfig",
    "D4PGLossSchema",
    "LrSchedule",
    "ModelConfig",
    "OptimConfig",
]

#: ``crr``: Wang et al.'s CRR, the paper's agent; ``crr_mc``: our variant that learns on
#: this project's data (Monte-Carlo critic, return-based advantage); ``bc``; ``d4pg``.
AgentName = choice("AgentName", ("crr", "crr_mc", "bc", "d4pg"))
CRRName = choice("CRRName", ("crr", "crr_mc"))
BCName = choice("BCName", ("bc",))
D4PGName = choice("D4PGName", ("d4pg",))
LrSchedule = choice("LrSchedule", ("constant", "cosine"))
CriticHead = choice("CriticHead", ("scalar", "categorical"))
TargetUpdate = choice("TargetUpdate", ("soft", "hard"))
PolicyKind = choice("PolicyKind", ("actor", "cwp"))


#: ``agent.loss`` of CRR (``crr``, ``crr_mc``): :class:`srl.objectives.CRRConfig`.
CRRLossSchema = enum_schema(CRRConfig, key="agent.loss", name="CRRLossSchema")
#: ``agent.loss`` of D4PG: :class:`srl.objectives.D4PGConfig`.
D4PGLossSchema = enum_schema(D4PGConfig, key="agent.loss", name="D4PGLossSchema")


@dataclass
class ModelConfig:
    """``agent.model``: the encoder and the actor (every agent has them).

    Attributes:
        hidden_dims: the actor's (and the critic's) MLP widths.
        actor_std: ``null``: a tanh-Gaussian with learned σ (CRR's); a float: a Gaussian
            with that fixed σ, a fraction of each action's half range (BC with it is MSE).
        hand_frame: features: also the object terms in the hand's frame
            (:class:`srl.envs.HandFrame`).
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    actor_std: Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    hand_frame: bool = True

    def __post_init__(self) -> None:
        if not self.hidden_dims or min(self.hidden_dims) < 1:
            raise ValueError(
                f"agent.model.hidden_dims must be widths >= 1, got {self.hidden_dims}."
            )
        if self.actor_std is not None and not self.actor_std > 0:
            raise ValueError(f"agent.model.actor_std must be > 0 or null, got {self.actor_std}.")


@dataclass
class CriticModelConfig(ModelConfig):
    """``agent.model`` of an actor-critic agent: also the critic's head."""

    critic: CriticHead = CriticHead.scalar  # scalar (MSE) | categorical (C51)
    num_atoms: int = 51  # categorical critic: atoms of the support
    v_min: float = 0.0  # categorical critic: lowest atom
    v_max: float = 25.0  # categorical critic: highest atom

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive("agent.model.num_atoms", self.num_atoms, 2)
        if not self.v_min < self.v_max:
            raise ValueError(
                f"agent.model.v_min must be < agent.model.v_max, got {self.v_min}, {self.v_max}."
            )


@dataclass
class OptimConfig:
    """``agent.optim``: Adam over every parameter of the loss.

    Attributes:
        lr: Adam's learning rate.
        lr_schedule: ``constant``, or ``cosine``: decays to 0 over ``train.steps``.
        clip_norm: the global gradient-norm clip (``null``: none).
    """

    lr: float = 3e-4
    lr_schedule: LrSchedule = LrSchedule.constant
    clip_norm: Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)

    def __post_init__(self) -> None:
        if not self.lr > 0:
            raise ValueError(f"agent.optim.lr must be > 0, got {self.lr}.")
        if self.clip_norm is not None and not self.clip_norm > 0:
            raise ValueError(f"agent.optim.clip_norm must be > 0 or null, got {self.clip_norm}.")


@dataclass
class AgentConfig:
    """``agent``: the offline learner (:mod:`srl.objectives`); the fields every agent has.

    Each agent's schema extends it: :class:`~srl.config.agent.CRRAgentConfig` (``crr``,
    ``crr_mc``), :class:`~srl.config.agent.D4PGAgentConfig` and
    :class:`~srl.config.agent.BCAgentConfig`, picked by ``name``
    (:meth:`AgentConfig.schema_for`). ``agent.loss`` is the loss's own options class.
    """

    name: AgentName = AgentName.crr  # crr | crr_mc | bc | d4pg
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    @property
    def reads_reward(self) -> bool:
        """Whether training reads ``("next", "reward")`` (BC does not: it needs no relabelling)."""
        return True

    @staticmethod
    def schema_for(node: Any) -> type[AgentConfig]:
        """The schema of the ``agent`` node ``node`` (a mapping), by its ``name``."""
        name = str(node.get("name"))
        check_choice("agent.name", name, AGENT_SCHEMAS)
        return AGENT_SCHEMAS[name]


@dataclass
class BCAgentConfig(AgentConfig):
    """``agent=bc``: behaviour cloning, the NLL of the logged actions; no critic, no reward."""

    name: BCName = BCName.bc

    @property
    def reads_reward(self) -> bool:
        return False


@dataclass
class _ActorCriticAgentConfig(AgentConfig):
    """The fields of an agent with a critic: its head, and how target networks follow."""

    model: CriticModelConfig = field(default_factory=CriticModelConfig)
    target_update: TargetUpdate = TargetUpdate.soft  # soft (tau) | hard (hard_interval)
    tau: float = 0.005  # soft target update rate
    hard_interval: int = 100  # hard updates: copy every hard_interval + 1 updates

    def __post_init__(self) -> None:
        check_positive("agent.hard_interval", self.hard_interval)
        if not 0 < self.tau <= 1:
            raise ValueError(f"agent.tau must be in (0, 1], got {self.tau}.")


@dataclass
class CRRAgentConfig(_ActorCriticAgentConfig):
    """``agent=crr`` (Wang et al.'s CRR) and ``agent=crr_mc`` (our variant): CRR's loss
    (:class:`srl.objectives.CRRConfig` under ``agent.loss``) and what acts in evaluation."""

    name: CRRName = CRRName.crr
    loss: CRRLossSchema = field(default_factory=CRRLossSchema)
    policy: PolicyKind = PolicyKind.actor  # what acts in evaluation: actor (its mode) | cwp
    cwp_samples: int = 4  # policy=cwp: actor samples ranked by Q

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive("agent.cwp_samples", self.cwp_samples)


@dataclass
class D4PGAgentConfig(_ActorCriticAgentConfig):
    """``agent=d4pg``: distributional DDPG (:class:`srl.objectives.D4PGConfig` under
    ``agent.loss``), the paper's supplementary comparison."""

    name: D4PGName = D4PGName.d4pg
    loss: D4PGLossSchema = field(default_factory=D4PGLossSchema)


#: Each agent's schema, by ``agent.name``.
AGENT_SCHEMAS: dict[str, type[AgentConfig]] = {
    "crr": CRRAgentConfig,
    "crr_mc": CRRAgentConfig,
    "d4pg": D4PGAgentConfig,
    "bc": BCAgentConfig,
}
