"""Every schema of srl's Hydra configuration, and the one place that validates a config.

Each group's YAML files (``conf/<group>/``) start from its ``schema``, registered here in
Hydra's ConfigStore, so a wrong type or an unknown named option fails while the config
composes, naming the key; :func:`validate` then runs every schema's ``__post_init__``
checks (which name the key and the allowed values), the top-level keys' included, and
fills the defaults that one group takes from another (:func:`resolve_defaults`).

Components keep the schema of their own options beside them (the reward methods'
:class:`~srl.rewards.config.RewardConfig`, the annotators'
:class:`~srl.data.annotate.SupervisionConfig`, the behaviour mix's
:class:`~srl.data.behaviour.BehaviourConfig`, the trainer's
:class:`~srl.trainers.TrainConfig`); this package gathers them with the groups that only
the composition layer reads into :data:`SCHEMAS`.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from srl.config.agent import (
    AGENT_SCHEMAS,
    AgentConfig,
    BCAgentConfig,
    CRRAgentConfig,
    D4PGAgentConfig,
)
from srl.config.choices import Choice, enum_schema
from srl.config.groups import (
    DataConfig,
    GenerateRunConfig,
    ObsConfig,
    RootConfig,
    ScaleConfig,
    TaskConfig,
)
from srl.config.pipeline import METHODS, STAGES, TIMESTEP_METHODS, PipelineConfig, job_methods
from srl.data.annotate import SupervisionConfig
from srl.data.behaviour import BehaviourConfig
from srl.rewards.config import RewardConfig
from srl.trainers.offline import TrainConfig

__all__ = [
    "CONF_DIR",
    "METHODS",
    "SCHEMAS",
    "STAGES",
    "TIMESTEP_METHODS",
    "AgentConfig",
    "BCAgentConfig",
    "BehaviourConfig",
    "CRRAgentConfig",
    "D4PGAgentConfig",
    "DataConfig",
    "GenerateRunConfig",
    "ObsConfig",
    "PipelineConfig",
    "RewardConfig",
    "RootConfig",
    "ScaleConfig",
    "SupervisionConfig",
    "TaskConfig",
    "TrainConfig",
    "compose",
    "differences",
    "env_kwargs",
    "flatten",
    "job_methods",
    "register_schemas",
    "resolve_defaults",
    "validate",
]

#: srl's Hydra configs (``conf/``), an absolute path: Hydra resolves a relative one from
#: a console script as a Python package.
CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")

#: The schema of every node of the composed config, by key: the groups, the plain nodes
#: (``data``, ``train``, ``behaviour``) and, under ``""``, the top-level keys.
SCHEMAS: dict[str, type] = {
    "agent": AgentConfig,
    "generate": GenerateRunConfig,
    "task": TaskConfig,
    "obs": ObsConfig,
    "scale": ScaleConfig,
    "reward": enum_schema(RewardConfig, key="reward", name="RewardSchema"),
    "supervision": enum_schema(SupervisionConfig, key="supervision", name="SupervisionSchema"),
    "pipeline": PipelineConfig,
    "data": DataConfig,
    "train": enum_schema(TrainConfig, key="train", name="TrainSchema"),
    "behaviour": BehaviourConfig,
}


def register_schemas() -> None:
    """Stores each node's schema as ``<key>/schema`` in Hydra's ConfigStore (``behaviour``'s
    pairs are tuples, which Hydra cannot compose onto: :func:`validate` checks it alone)."""
    store = ConfigStore.instance()
    for group, node in SCHEMAS.items():
        if group != "behaviour":
            store.store(group=group, name="schema", node=node)
    for schema in dict.fromkeys(AGENT_SCHEMAS.values()):  # agent/schema_crr, ..._d4pg, ..._bc
        name = schema.__name__.removesuffix("AgentConfig").lower()
        store.store(group="agent", name=f"schema_{name}", node=schema)


def _plain(value):
    """``value`` with every :class:`~srl.config.choices.Choice` member replaced by its
    string, in place through dataclasses and lists: what a job saves (reward models,
    checkpoints, JSON) then holds plain values, which weights-only loading accepts."""
    if isinstance(value, Choice):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            object.__setattr__(value, f.name, _plain(getattr(value, f.name)))
        return value
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


#: :func:`_checked`'s results by (key, schema, the node's values as JSON): a study's plan
#: validates each cell's groups once per method and candidate (about 30 times a cell, most
#: of them the same nodes), and a schema's merge costs tens of milliseconds.
_CHECKED: dict[tuple[str, type, str], object] = {}
_CHECKED_MAX = 1024


def _checked(key: str, schema: type, node) -> object:
    """``node`` merged onto ``schema`` (types, named options), instantiated (checks) and
    made plain (:func:`_plain`); a fresh copy of the object made for equal values before
    (:data:`_CHECKED`), so a caller may change what it gets. A refused node is checked again
    each time."""
    try:
        if isinstance(node, DictConfig):  # resolved here: interpolations read the whole cfg
            node = OmegaConf.to_container(node, resolve=True)
        # json keeps 1, 1.0 and True apart; repr: a value YAML does not make (a Choice)
        memo = (key, schema, json.dumps(node, sort_keys=True, default=repr))
        if memo in _CHECKED:
            return copy.deepcopy(_CHECKED[memo])
        merged = OmegaConf.merge(OmegaConf.structured(schema), node)
    except OmegaConfBaseException as error:
        where = f"{key}.{error.full_key}" if key and error.full_key else key or error.full_key
        raise ValueError(f"{where}: {error.msg}") from None
    checked = _plain(OmegaConf.to_object(merged))
    if len(_CHECKED) >= _CHECKED_MAX:
        _CHECKED.clear()
    _CHECKED[memo] = copy.deepcopy(checked)
    return checked


def resolve_defaults(cfg: DictConfig) -> DictConfig:
    """``cfg`` with the options whose default another group gives filled in (a copy).

    * ``reward.t0`` (tgr, tgr_i) left ``null`` is the task's ``task.tgr_t0``: TGR's t0 is
      selected per task on V (``conf/task/*.yaml`` records each task's sweep).

    Examples:
        >>> cfg = compose(["task=slide", "reward=tgr"])
        >>> cfg.reward.t0 is None, resolve_defaults(cfg).reward.t0
        (True, 100)
    """
    cfg = cfg.copy()
    if "reward" in cfg and "task" in cfg and cfg.reward.get("t0", 0) is None:
        cfg.reward.t0 = cfg.task.tgr_t0
    return cfg


def validate(cfg: DictConfig) -> dict:
    """Instantiates every node's schema, running its checks and those that read two groups
    (``reward.ot_input=embedding`` needs ``obs.encoder``), on ``cfg`` with
    :func:`resolve_defaults` applied; returns the objects by key (the top-level keys under
    ``"root"``).

    Raises:
        ValueError: a value of the wrong type or out of range, naming its key.
    """
    cfg = resolve_defaults(cfg)
    top = {key: cfg[key] for key in ("seed", "device", "gamma", "resume") if key in cfg}
    groups = {"root": _checked("", RootConfig, top)}  # first: other nodes interpolate them
    for key, schema in SCHEMAS.items():
        if key in cfg:
            if hasattr(schema, "schema_for"):  # a group whose options have their own schemas
                schema = schema.schema_for(cfg[key])
            groups[key] = _checked(key, schema, cfg[key])
    _check_across(groups)
    return groups


def _check_across(groups: dict) -> None:
    """The checks of an option that needs another group's: ``reward.ot_input=embedding``
    reads ``obs.encoder``."""
    reward, obs = groups.get("reward"), groups.get("obs")
    if reward is not None and obs is not None and reward.reads_embedding and not obs.encoder:
        raise ValueError(
            "reward.ot_input=embedding needs obs.encoder, the frozen pixel encoder whose "
            "embeddings OT compares: an srl-reward run's reward_model.pt with "
            "obs.reward=pixels, e.g. obs.encoder=runs/srl-reward/<run>/reward=tgr_i,"
            "supervision=episode,budget=1/reward_model.pt, or an srl-encoder run's encoder.pt; "
            "or use reward.ot_input=features."
        )


def flatten(node, prefix: str = "") -> dict:
    """A nested mapping as ``{"dotted.key": leaf}``.

    Examples:
        >>> flatten({"agent": {"optim": {"lr": 0.1}}, "seed": 0})
        {'agent.optim.lr': 0.1, 'seed': 0}
    """
    if isinstance(node, dict):
        return {
            k: v for key, sub in node.items() for k, v in flatten(sub, f"{prefix}{key}.").items()
        }
    return {prefix[:-1]: node}


def differences(before: dict, now: dict, decides=lambda key: True) -> list[str]:
    """The dotted keys (sorted) whose values differ between two nested configs, among
    those ``decides`` keeps: what a job names when it refuses to mix two configs."""
    before, now = flatten(before), flatten(now)
    return sorted(
        k for k in before.keys() | now.keys() if decides(k) and before.get(k) != now.get(k)
    )


def compose(overrides: list[str] = (), *, config_name: str = "config") -> DictConfig:
    """srl's composed config with ``overrides``, as the console scripts see it (no Hydra
    run: ``${hydra:...}`` interpolations, e.g. ``run_name``, do not resolve).

    Examples:
        >>> cfg = compose(["task=lift", "obs=features", "scale=tiny"])
        >>> cfg.data.name, validate(cfg)["reward"].t0
        ('lift-features-tiny-seed0', 150)
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return hydra_compose(config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return hydra_compose(config_name, overrides=list(overrides))


def env_kwargs(task: TaskConfig, obs: ObsConfig) -> dict:
    """The keyword arguments of :func:`srl.envs.make_env` (after the task's name) that the
    ``task`` and ``obs`` groups fix: what the env emits and when its episodes end."""
    return dict(
        obs=str(obs.env), image_size=obs.image_size, max_steps=task.max_steps,
        steps_after_success=task.steps_after_success, success_hold=task.success_hold,
    )  # fmt: skip


register_schemas()
