"""``pipeline``: which methods a job runs and which of its stages, validated before any compute.

Also the OmegaConf resolvers that name run folders (``srl_methods``, ``srl_agent``,
``srl_supervision``, ``srl_extra``),
registered on import so that every srl app's ``hydra.run.dir`` resolves.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import OmegaConf

from srl.metrics import METRICS
from srl.rewards.config import LEARNED_METHODS, RewardConfig, reads_option, takes_threshold

log = logging.getLogger(__name__)

#: The stages of a job, in order: each reads the outputs of the ones before it (``ope``
#: runs only with ``pipeline.ope.enabled``).
STAGES = ("generate", "annotate", "reward", "relabel", "train", "ope", "evaluate", "report")
#: The rewards off-policy evaluation may fit on, none of them the ground truth: the learned
#: reward of the relabelled dataset, or the annotators' step labels of V only.
OPE_SIGNALS = ("learned", "validation")
#: How FQE's target critic follows the online one.
OPE_TARGET_UPDATES = ("soft", "hard")
#: The reward-learning methods, and ``bc`` (behaviour cloning on D_E, no reward).
METHODS = (
    "gt",
    "bc",
    "sqil",
    "oril",
    "tgr",
    "tgr_i",
    "sup_demo",
    "sup_and_flat",
    "constant",
    "gt_demos",
    "oril_i",
    "ot",
    "tgr_and_sup",
)
#: Methods that learn from D_0's per-step labels: they always run on timestep supervision.
TIMESTEP_METHODS = ("sup_demo", "sup_and_flat")
#: Supervision kinds whose annotators give D_0's per-step labels (the others have none).
STEP_LABELLED = ("timestep", "mixed")

__all__ = [
    "METHODS",
    "OPE_SIGNALS",
    "STAGES",
    "STEP_LABELLED",
    "TIMESTEP_METHODS",
    "OPEConfig",
    "PipelineConfig",
    "SelectConfig",
    "SelectGrid",
    "job_methods",
]


def _check_names(key: str, values, allowed) -> None:
    for value in values:
        if value not in allowed:
            raise ValueError(f"{key}: {value!r} is not allowed; choose from: {', '.join(allowed)}.")
    if len(set(values)) != len(values):
        raise ValueError(f"{key} lists a name twice: {list(values)}.")


@dataclass
class SelectGrid:
    """``pipeline.select.grid``: the values of each reward option that model selection tries
    (``null``: the option stays as the ``reward`` group sets it). The paper's sweep
    (Sec. 4.4): ORIL's regulariser, TGR's t0, learning rate and batch size.

    Attributes:
        lr, batch_size, weight_decay, steps: every learned reward reads them.
        t0: TGR and TGR-i (eq. 3).
        iterations: TGR-i's refinement iterations (eq. 5-6).
        regularizer, eta: ORIL's regulariser (eq. 2 and its PU variants) and PU class prior.
        flat_weight: sup-and-flat's weight of eq. 8's flat term.
    """

    # OmegaConf reads typing.Optional and typing.List, which type-check each value.
    lr: Optional[list[float]] = None  # noqa: UP045
    batch_size: Optional[list[int]] = None  # noqa: UP045
    weight_decay: Optional[list[float]] = None  # noqa: UP045
    steps: Optional[list[int]] = None  # noqa: UP045
    t0: Optional[list[int]] = None  # noqa: UP045
    iterations: Optional[list[int]] = None  # noqa: UP045
    regularizer: Optional[list[str]] = None  # noqa: UP045
    eta: Optional[list[float]] = None  # noqa: UP045
    flat_weight: Optional[list[float]] = None  # noqa: UP045

    def __post_init__(self) -> None:
        for key, values in self.items():
            if not values:
                raise ValueError(f"pipeline.select.grid.{key} is empty: give values, or null.")
            if len(set(values)) != len(values):
                raise ValueError(f"pipeline.select.grid.{key} lists a value twice: {values}.")
            for value in values:  # the reward group's own range checks
                try:
                    RewardConfig(**{key: value})
                except ValueError as error:
                    raise ValueError(f"pipeline.select.grid.{key}: {error}") from None

    def items(self) -> list[tuple[str, list]]:
        """``(option, values)`` of the options it varies, in declaration order."""
        return [
            (f.name, list(getattr(self, f.name)))
            for f in dataclasses.fields(self)
            if getattr(self, f.name) is not None
        ]


@dataclass
class SelectConfig:
    """``pipeline.select``: reward-model selection on V (paper Sec. 4.4, "Model selection").

    With ``metrics`` given, each learned-reward method (:data:`LEARNED_METHODS`) of a job
    trains one reward model per setting of ``grid`` (its candidates, in
    ``<method>/candidates/<setting>/``), picks per metric the candidate that scores best
    on V, and trains and evaluates a policy from each pick (once per distinct pick) into
    ``<method>/best-<metric>/``, whose ``result.json`` names the metric and the setting.
    A method reads only the grid's options it has (``t0`` for TGR and TGR-i, ``eta`` and
    ``regularizer`` for ORIL; ``lr``, ``batch_size`` and the others for all): one with
    none of them has one candidate, which every metric picks. GT, BC and the fixed
    baselines are not selected.

    Attributes:
        metrics: the V metrics that each pick a model (``[precision, f_score, auc_pr]``, the
            paper's); empty: no selection, one reward model per method as configured.
        grid: the values to try per option (:class:`SelectGrid`); the candidates are the
            product of those a method reads.
    """

    metrics: list[str] = field(default_factory=list)
    grid: SelectGrid = field(default_factory=SelectGrid)

    def __post_init__(self) -> None:
        if isinstance(self.grid, dict):
            self.grid = SelectGrid(**self.grid)
        _check_names("pipeline.select.metrics", self.metrics, METRICS)
        if self.grid.items() and not self.metrics:
            raise ValueError(
                "pipeline.select.grid is set but pipeline.select.metrics is empty: name the "
                "metrics that pick among the grid's models (e.g. [precision, f_score, auc_pr])."
            )

    @property
    def active(self) -> bool:
        return bool(self.metrics)

    def selects(self, method: str) -> bool:
        """Whether ``method``'s reward model is chosen among candidates."""
        return self.active and method in LEARNED_METHODS

    def candidates(self, method: str) -> list[dict[str, Any]]:
        """The settings ``method`` tries: the product of the grid's options it reads, in
        the grid's order (``[{}]``: none of them, one candidate as configured)."""
        settings: list[dict[str, Any]] = [{}]
        for key, values in self.grid.items():
            if reads_option(method, key):
                settings = [{**done, key: value} for done in settings for value in values]
        return settings


@dataclass
class OPEConfig:
    """``pipeline.ope``: off-policy evaluation of each trained policy, without rollouts.

    With ``enabled``, the ``ope`` stage (after ``train``) fits fitted Q evaluation
    (:func:`srl.jobs.ope.run_fqe`) of the method's final policy on logged transitions whose
    reward is ``signal``, and the evaluate stage writes its estimate into ``result.json``
    (``ope``), which ``srl-report`` ranks against the final success rate. Off by default:
    the default pipeline's cost and its stages' hashes are unchanged.

    Attributes:
        enabled: run the ``ope`` stage.
        signal: the reward FQE fits on: ``learned`` (the relabelled dataset the policy
            trained on, fitted on D; not for BC, which has none) or ``validation`` (the
            annotators' per-step labels of V only, fitted on V). Either way the estimate is
            the mean over the start states of the annotations' ``policy_only`` episodes,
            which neither reward learning nor the fit saw.
        steps: FQE's gradient steps (>= 1).
        batch: transitions per step (>= 1).
        lr: Adam's learning rate (> 0).
        target_update: ``soft`` (``tau``) or ``hard`` (a copy every ``hard_interval`` steps).
        tau: the soft update's rate, in (0, 1].
        hard_interval: steps between hard copies (>= 1).
        hidden_dims: the critic's MLP widths; ``null``: the agent's (``agent.model.hidden_dims``).
    """

    enabled: bool = False
    signal: str = "learned"
    steps: int = 5000
    batch: int = 256
    lr: float = 3e-4
    target_update: str = "soft"
    tau: float = 0.005
    hard_interval: int = 100
    hidden_dims: Optional[list[int]] = None  # noqa: UP045 (OmegaConf reads typing.Optional)

    def __post_init__(self) -> None:
        for key, value, allowed in (
            ("signal", self.signal, OPE_SIGNALS),
            ("target_update", self.target_update, OPE_TARGET_UPDATES),
        ):
            if value not in allowed:
                raise ValueError(
                    f"pipeline.ope.{key}={value!r} is not allowed; choose one of: "
                    f"{', '.join(allowed)}."
                )
        for key in ("steps", "batch", "hard_interval"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"pipeline.ope.{key} must be an integer >= 1, got {value!r}.")
        if not self.lr > 0:
            raise ValueError(f"pipeline.ope.lr must be > 0, got {self.lr!r}.")
        if not 0 < self.tau <= 1:
            raise ValueError(f"pipeline.ope.tau must be in (0, 1], got {self.tau!r}.")
        if self.hidden_dims is not None and (not self.hidden_dims or min(self.hidden_dims) < 1):
            raise ValueError(
                f"pipeline.ope.hidden_dims must be widths >= 1 (or null), got {self.hidden_dims}."
            )

    def settings(self) -> dict:
        """What decides the estimate (all but ``enabled``): the stage's hashed config."""
        return {k: v for k, v in dataclasses.asdict(self).items() if k != "enabled"}


@dataclass
class PipelineConfig:
    """``pipeline``: what one ``srl-pipeline`` job runs.

    Attributes:
        methods: the methods to run, each into ``<job dir>/<method>/``; ``null`` picks
            them from the groups (see :func:`job_methods`).
        stages: the stages to run (a subset of :data:`STAGES`); the others must have run
            already, with the same configuration, if a selected stage reads them.
        skip: stages not to run even when listed in ``stages`` (``generate`` skipped:
            use whatever dataset ``data.root/data.name`` holds).
        force: stages to run again even when their ``done.json`` matches.
        report_episodes: the evaluate stage's report evaluation: each policy's final
            weights on this many episodes of ``report_seed`` (``0``: none, the last
            training evaluation is the figure); the scale's ``report_episodes``.
        report_seed: the env seed of the report evaluation: start states that the
            training evaluations (``train.eval_seed``, what a checkpoint choice may look
            at) never use; the two must differ.
        records: a folder (e.g. ``results/study/fig3``) that keeps each finished method's
            records and whose records skip a method already done with the same settings,
            on any machine (:mod:`srl.pipeline.records`); ``null``: none.
        share: a folder of pointers to finished stage outputs that other job folders
            copy instead of computing a stage of the same hash again
            (:mod:`srl.pipeline.share`; the experiment files set ``multirun/shared``);
            ``null``: none.
        select: reward-model selection on V (:class:`SelectConfig`); off by default.
        ope: off-policy evaluation of each policy (:class:`OPEConfig`); off by default.
    """

    methods: Optional[list[str]] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    stages: list[str] = field(default_factory=lambda: list(STAGES))
    skip: list[str] = field(default_factory=list)
    force: list[str] = field(default_factory=list)
    report_episodes: int = 0
    report_seed: int = 3000
    records: Optional[str] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    share: Optional[str] = None  # noqa: UP045
    select: SelectConfig = field(default_factory=SelectConfig)
    ope: OPEConfig = field(default_factory=OPEConfig)

    def __post_init__(self) -> None:
        if isinstance(self.select, dict):
            self.select = SelectConfig(**self.select)
        if isinstance(self.ope, dict):
            self.ope = OPEConfig(**self.ope)
        if self.report_episodes < 0:
            raise ValueError(f"pipeline.report_episodes must be >= 0, got {self.report_episodes}.")
        if self.report_seed < 0:
            raise ValueError(f"pipeline.report_seed must be >= 0, got {self.report_seed}.")
        if self.methods is not None:
            if not self.methods:
                raise ValueError("pipeline.methods is empty; name at least one method, or null.")
            _check_names("pipeline.methods", self.methods, METHODS)
        _check_names("pipeline.stages", self.stages, STAGES)
        _check_names("pipeline.skip", self.skip, STAGES)
        _check_names("pipeline.force", self.force, STAGES)
        # a disabled ope stage runs nothing: it does not count as a stage left to run
        runs = [s for s in self.stages if s not in self.skip and (s != "ope" or self.ope.enabled)]
        if not runs:
            raise ValueError(
                f"pipeline.stages={self.stages} minus pipeline.skip={self.skip} leaves no stage."
            )

    @property
    def selected(self) -> list[str]:
        """The stages that run, in pipeline order."""
        return [s for s in STAGES if s in self.stages and s not in self.skip]


def job_methods(methods, reward_method: str, agent: str) -> list[str]:
    """The methods one job runs.

    ``[bc]`` with ``agent=bc`` (BC learns no reward: it is the only method that agent
    runs); else ``pipeline.methods`` if given (``reward=compare``, the built-in default,
    sets it); else the ``reward`` group's method.
    """
    if agent == "bc":
        if methods is not None and list(methods) != ["bc"]:
            log.info("agent=bc trains BC only: pipeline.methods=%s is not run", list(methods))
        return ["bc"]
    if methods is not None:
        return list(methods)
    return [reward_method]


def _methods_tag(methods, reward_method, agent) -> str:
    return "+".join(job_methods(methods, reward_method, agent))


def _agent_tag(agent: str, methods_tag: str) -> str:
    return "bc" if methods_tag == "bc" else agent


def _supervision_tag(kind: str, methods_tag: str) -> str:
    methods = methods_tag.split("+")
    if kind not in STEP_LABELLED and all(m in TIMESTEP_METHODS for m in methods):
        return "timestep"  # they run on timestep supervision (srl.pipeline.run.method_overrides)
    return kind


def _relabel_tag(threshold, methods_tag: str, learned: bool = False) -> str:
    """``,threshold=<t>`` where ``reward.threshold`` thresholds a method of the job
    (:func:`~srl.rewards.config.takes_threshold`, as the relabel stage decides): a
    thresholded cell is a folder and a record of its own, beside the R one."""
    methods = methods_tag.split("+")
    if threshold is None or not any(takes_threshold(m, learned) for m in methods):
        return ""
    return f",threshold={float(threshold):g}"


#: Longer override lists are named by a hash: a folder name must stay under 255 bytes.
MAX_EXTRA = 100


def folder_name(text: str, long_prefix: str) -> str:
    """``text`` as one folder name: "/" written %2F (and "%" itself %25), as in URLs, so a
    path value is one folder, not nested ones; longer than :data:`MAX_EXTRA`, its hash
    after ``long_prefix``."""
    text = text.replace("%", "%25").replace("/", "%2F")
    if len(text) > MAX_EXTRA:
        return long_prefix + hashlib.sha256(text.encode()).hexdigest()[:10]
    return text


def _extra(override_dirname: str) -> str:
    if not override_dirname:
        return ""
    # the full list of a hashed name is in .hydra/overrides.yaml
    return "," + folder_name(override_dirname, "overrides=")


OmegaConf.register_new_resolver("srl_methods", _methods_tag, replace=True)
OmegaConf.register_new_resolver("srl_agent", _agent_tag, replace=True)
OmegaConf.register_new_resolver("srl_supervision", _supervision_tag, replace=True)
OmegaConf.register_new_resolver("srl_relabel", _relabel_tag, replace=True)
OmegaConf.register_new_resolver("srl_extra", _extra, replace=True)
