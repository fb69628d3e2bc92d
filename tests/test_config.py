"""Every combination of the Hydra groups composes and validates; bad values name the key."""

from __future__ import annotations

import itertools
from dataclasses import asdict, fields
from pathlib import Path
from typing import Literal, get_args, get_origin, get_type_hints

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from srl.config import BCAgentConfig, CRRAgentConfig, D4PGAgentConfig, validate
from srl.config.agent import AGENT_SCHEMAS, CRRLossSchema, D4PGLossSchema
from srl.objectives import CRRConfig, D4PGConfig
from srl.rewards.config import RewardConfig

CONF = Path(__file__).resolve().parents[1] / "conf"


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def make(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=overrides)


def test_every_group_has_its_options():
    assert options("task") == sorted(
        ["box", "insertion", "slide", "stack_banana", "lift", "place_cradle"]
    )
    assert options("obs") == ["both", "embedding", "features", "pixels"]
    assert options("scale") == ["cpu", "paper", "quick", "tiny"]


@pytest.mark.parametrize(
    "task, obs, scale",
    list(itertools.product(options("task"), options("obs"), options("scale"))),
)
def test_every_combination_composes_and_validates(task, obs, scale):
    # obs=embedding names its encoder (a reward run's file) and emits pixels
    encoder = ["obs.encoder=reward_model.pt"] if obs == "embedding" else []
    cfg = make([f"task={task}", f"obs={obs}", f"scale={scale}", *encoder])
    objects = validate(cfg)
    assert objects["task"].name == task
    assert objects["obs"].env == ("pixels" if obs == "embedding" else obs)
    assert objects["scale"].name == scale
    assert cfg.demo.episodes == objects["scale"].demo_episodes


def test_wrong_type_fails_at_composition_naming_the_key():
    with pytest.raises(ConfigCompositionException, match="max_steps"):
        make(["task.max_steps=many"])


@pytest.mark.parametrize(
    "override, key",
    [
        ("obs.env=rgb", "obs.env"),
        ("agent.loss.weight=softmax", "agent.loss.weight"),
        ("scale.name=huge", "scale.name"),
        ("generate.backend=slurm", "generate.backend"),
        ("train.steps=many", "train.steps"),
        ("data.seed=x1", "data.seed"),
        ("reward.method=airl", "reward.method"),
        ("reward.combine=max", "reward.combine"),
        ("supervision.kind=frames", "supervision.kind"),
        ("train.logger=mlflow", "train.logger"),
        ("train.precision=fp16", "train.precision"),
        ("scale.train_precision=int8", "scale.train_precision"),
    ],
)
def test_named_options_and_types_fail_at_composition_naming_the_key(override, key):
    with pytest.raises(ConfigCompositionException) as error:
        make([override])
    text = str(error.value) + str(error.value.__cause__)
    assert key.split(".")[-1] in text and override.split("=")[1] in text


@pytest.mark.parametrize(
    "override, match",
    [
        ("seed=abc", "seed: Value 'abc' of type 'str' could not be converted to Integer"),
        ("seed=-1", "seed must be >= 0"),
        ("data.name=..", "data.name='..' must be one folder name"),
        ("data.name=a/b", "data.name='a/b' must be one folder name"),
        ("behaviour.noise=[0.5,0.1]", r"noise must be two numbers in \[0.0, 0.05\]"),
        ("gamma=1.5", r"gamma must be in \(0, 1\]"),
    ],
)
def test_top_level_and_plain_nodes_are_validated_naming_the_key(override, match):
    with pytest.raises(ValueError, match=match):
        validate(make([override]))


@pytest.mark.parametrize(
    "scale, precision", [("tiny", "fp32"), ("quick", "fp32"), ("cpu", "auto"), ("paper", "auto")]
)
def test_each_scale_says_the_agents_precision(scale, precision):
    assert validate(make([f"scale={scale}"]))["train"].precision == precision


@pytest.mark.parametrize(
    "scale, precision", [("tiny", "fp32"), ("quick", "fp32"), ("cpu", "auto"), ("paper", "auto")]
)
def test_each_scale_says_the_pixel_reward_nets_precision(scale, precision):
    assert validate(make([f"scale={scale}"]))["reward"].pixel_precision == precision
    # the command line's choice wins over the scale's, and a bad one is refused by name
    chosen = validate(make([f"scale={scale}", "reward.pixel_precision=bf16"]))
    assert chosen["reward"].pixel_precision == "bf16"
    with pytest.raises(ConfigCompositionException) as error:
        make([f"scale={scale}", "scale.reward_pixel_precision=fp16"])
    assert "reward_pixel_precision" in str(error.value) + str(error.value.__cause__)


def test_the_pixel_precision_keys_only_the_methods_that_fit_a_net():
    from srl.rewards import METHODS, RewardConfig

    fit = {m for m in METHODS if RewardConfig(method=m).reads("pixel_precision")}
    assert set(METHODS) - fit == {"sqil", "ot", "gt", "gt_demos", "constant"}
    for method in METHODS:
        for choice in ("auto", "bf16", "fp32"):
            record = RewardConfig(method=method, pixel_precision=choice).record()
            # the others keep the records made before the cpu scale's default became auto
            assert record["pixel_precision"] == (choice if method in fit else "fp32")
    learned = RewardConfig(method="gt", learned=True, pixel_precision="auto").record()
    assert learned["pixel_precision"] == "auto"  # a learned GT classifier fits a net


def test_validated_options_compare_and_print_as_their_strings():
    objects = validate(make(["obs=features", "agent.loss.weight=binary"]))
    assert objects["obs"].policy == "features" and f"{objects['agent'].loss.weight}" == "binary"
    assert objects["root"].seed == 0 and objects["data"].name == "box-features-cpu-seed0"


@pytest.mark.parametrize(
    "override, match",
    [
        ("task.name=stack", "task.name='stack' is not allowed; choose one of: box"),
        ("obs.image_size=0", "obs.image_size must be >= 1"),
        ("task.success_hold=0", "task.success_hold must be >= 1"),
        ("obs.reward=pixels", None),
    ],
)
def test_invalid_values_fail_validation_naming_the_key(override, match):
    cfg = make(["obs=features", override] if override.startswith("obs.reward") else [override])
    with pytest.raises(ValueError, match=match or "obs.reward='pixels' needs the env to emit it"):
        validate(cfg)


def test_validation_of_equal_nodes_is_made_once_and_each_caller_gets_its_own_objects():
    import srl.config as config

    cfg = make(["reward=tgr"])
    config._CHECKED.clear()
    first = validate(cfg)
    made = len(config._CHECKED)
    second = validate(cfg)
    assert (
        len(config._CHECKED) == made and first == second and first["reward"] is not second["reward"]
    )
    second["reward"].lr = 123.0  # a caller's change stays its own
    assert validate(cfg)["reward"].lr == first["reward"].lr != 123.0
    # other values are checked on their own: 1 and 1.0 are not the same node
    assert validate(make(["reward=tgr", "reward.lr=1"]))["reward"].lr == 1
    assert len(config._CHECKED) == made + 1
    for _ in range(2):  # a refused node is refused every time, never remembered
        with pytest.raises(ValueError, match="obs.image_size must be >= 1"):
            validate(make(["obs.image_size=0"]))


def test_reward_budget_takes_the_pixel_settings_for_pixel_nets_only():
    scale = validate(make(["scale=cpu"]))["scale"]
    assert scale.reward_pixel_steps is not None  # the cpu scale trains pixel nets on less
    assert scale.reward_budget("features") == (scale.reward_steps, scale.reward_batch)
    assert scale.reward_budget("pixels") == (scale.reward_pixel_steps, scale.reward_pixel_batch)
    paper = validate(make(["scale=paper"]))["scale"]  # null: the same as features
    assert paper.reward_budget("pixels") == paper.reward_budget("features")
    with pytest.raises(ValueError, match="scale.reward_pixel_batch must be >= 1"):
        validate(make(["scale.reward_pixel_batch=0"]))


@pytest.mark.parametrize(
    "scale, episode, timestep, validation",
    [("paper", 1 / 16, 1 / 128, 0.025), ("tiny", 1 / 16, 1 / 128, 0.025), ("cpu", 0.5, 0.125, 0.1)],
)
def test_the_supervision_draws_with_the_scales_annotation_amounts(
    scale, episode, timestep, validation
):
    for kind, p in (("episode", episode), ("timestep", timestep)):
        supervision = validate(make([f"scale={scale}", f"supervision={kind}"]))["supervision"]
        assert (supervision.probability, supervision.validation_fraction) == (p, validation)
    # an explicit supervision setting wins over the scale's
    cfg = make(["scale=cpu", "supervision.probability=0.25", "supervision.validation_fraction=0.2"])
    assert validate(cfg)["supervision"].kwargs()["probability"] == 0.25
    assert validate(cfg)["supervision"].kwargs()["validation_fraction"] == 0.2


@pytest.mark.parametrize(
    "override, match",
    [
        ("scale.episode_probability=0", r"scale.episode_probability must lie in \(0, 1\], got 0"),
        ("scale.timestep_probability=1.5", r"scale.timestep_probability must lie in \(0, 1\]"),
        ("scale.validation_fraction=1.0", r"scale.validation_fraction must lie in \(0, 1\), got"),
    ],
)
def test_bad_annotation_amounts_fail_naming_the_scale_key(override, match):
    with pytest.raises(ValueError, match=match):
        validate(make([override]))


@pytest.mark.parametrize("method", ["tgr", "tgr_i"])
def test_tgr_t0_defaults_to_the_tasks_and_an_override_wins(method):
    t0 = {
        task: validate(make([f"task={task}", f"reward={method}"]))["reward"].t0
        for task in options("task")
    }
    assert t0 == {task: validate(make([f"task={task}"]))["task"].tgr_t0 for task in options("task")}
    assert t0["slide"] == 100 and t0["insertion"] == 250 and t0["box"] == 150
    assert validate(make(["task=slide", f"reward={method}", "reward.t0=30"]))["reward"].t0 == 30
    with pytest.raises(ValueError, match="task.tgr_t0 must be >= 0"):
        validate(make(["task.tgr_t0=-1"]))


# --- agent: Wang et al.'s CRR, our variant, and the loss's options under agent.loss ---


def agent(name: str, *overrides: str):
    return validate(make([f"agent={name}", *overrides]))["agent"]


def test_agent_crr_composes_to_the_papers_crr():
    crr = agent("crr")
    assert isinstance(crr, CRRAgentConfig) and isinstance(crr.loss, CRRConfig)
    loss, model, optim = crr.loss, crr.model, crr.optim
    # A = Q(s, a) - mean_j Q(s, a_j) over 4 policy samples, f = min(exp(A), 20), TD critic
    assert (loss.weight, loss.advantage, loss.advantage_q) == ("exp", "mean", "critic")
    assert (loss.beta, loss.max_weight, loss.num_action_samples) == (1.0, 20.0, 4)
    assert loss.return_weight == 0.0
    assert model.actor_std is None and model.critic == "categorical"  # learned σ; C51
    assert (optim.lr, optim.lr_schedule) == (1e-4, "constant")
    assert (crr.target_update, crr.hard_interval, crr.policy) == ("hard", 99, "actor")
    # CRRConfig's own defaults are the same CRR
    assert asdict(loss) == asdict(CRRConfig())


def test_agent_crr_mc_composes_to_our_tuned_variant():
    mc = agent("crr_mc")
    assert isinstance(mc, CRRAgentConfig) and mc.name == "crr_mc"
    assert (mc.loss.weight, mc.loss.advantage, mc.loss.advantage_q) == ("binary", "mean", "return")
    assert mc.loss.return_weight == 1.0 and mc.model.critic == "categorical"
    assert mc.model.actor_std == 0.1 and mc.optim.lr_schedule == "cosine"
    assert (mc.target_update, mc.tau) == ("soft", 0.005)


def test_each_agent_has_its_own_schema():
    assert options("agent") == ["bc", "crr", "crr_mc", "d4pg"]
    bc, d4pg = agent("bc"), agent("d4pg")
    assert isinstance(bc, BCAgentConfig) and not hasattr(bc, "loss") and not bc.reads_reward
    assert isinstance(d4pg, D4PGAgentConfig) and isinstance(d4pg.loss, D4PGConfig)
    assert d4pg.reads_reward and d4pg.model.critic == "categorical"
    assert {name: schema.__name__ for name, schema in AGENT_SCHEMAS.items()} == {
        "crr": "CRRAgentConfig", "crr_mc": "CRRAgentConfig",
        "d4pg": "D4PGAgentConfig", "bc": "BCAgentConfig",
    }  # fmt: skip


@pytest.mark.parametrize(
    "schema, config", [(CRRLossSchema, CRRConfig), (D4PGLossSchema, D4PGConfig)]
)
def test_a_loss_schema_keeps_its_configs_fields_defaults_and_values(schema, config):
    assert issubclass(schema, config)
    assert [f.name for f in fields(schema)] == [f.name for f in fields(config)]
    assert asdict(schema()) == asdict(config())
    hints, schema_hints = get_type_hints(config), get_type_hints(schema)
    for name, hint in hints.items():
        if get_origin(hint) is Literal:  # a named option: the same values, as an enum
            assert [str(v) for v in schema_hints[name]] == list(get_args(hint)), name
        else:
            assert schema_hints[name] == hint, name


def test_a_bad_loss_option_fails_at_composition_naming_agent_loss_weight():
    with pytest.raises(ConfigCompositionException) as error:
        make(["agent.loss.weight=softmax"])
    text = str(error.value) + str(error.value.__cause__)
    assert "full_key: agent.loss.weight" in text and "'softmax'" in text
    assert "[exp, binary, bc]" in text


@pytest.mark.parametrize(
    "overrides, key",
    [
        (["agent.optim.lr_schedule=linear"], "agent.optim.lr_schedule"),
        (["agent.model.critic=quantile"], "agent.model.critic"),
        (["agent=bc", "agent.policy=cwp"], "agent.policy"),  # CWP is CRR's
        (["agent=bc", "agent.loss.weight=exp"], "agent.loss"),  # BC has no loss options
        (["agent=d4pg", "agent.loss.weight=exp"], "agent.loss.weight"),
        (["agent.name=bc"], "agent.name"),  # crr's schema: crr | crr_mc
    ],
)
def test_agent_keys_and_options_are_checked_at_composition(overrides, key):
    with pytest.raises(ConfigCompositionException) as error:
        make(overrides)
    assert f"full_key: {key}" in str(error.value) + str(error.value.__cause__)


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["agent.loss.beta=0"], r"agent.loss.beta must be > 0, got 0.0"),
        (["agent.loss.return_weight=2"], r"agent.loss.return_weight must be in \[0, 1\]"),
        (["agent.loss.num_action_samples=0"], "agent.loss.num_action_samples must be an integer"),
        (["agent=d4pg", "agent.loss.num_qvalue_nets=0"], "agent.loss.num_qvalue_nets must be"),
        (["agent.model.v_max=-1"], "agent.model.v_min must be < agent.model.v_max"),
        (["agent.model.actor_std=0"], "agent.model.actor_std must be > 0 or null"),
        (["agent=bc", "agent.model.hidden_dims=[]"], "agent.model.hidden_dims must be widths"),
        (["agent.optim.lr=0"], "agent.optim.lr must be > 0"),
        (["agent.optim.clip_norm=-1"], "agent.optim.clip_norm must be > 0 or null"),
        (["agent.tau=0"], r"agent.tau must be in \(0, 1\]"),
        (["agent.cwp_samples=0"], "agent.cwp_samples must be >= 1"),
    ],
)
def test_agent_values_are_validated_naming_the_key(overrides, match):
    with pytest.raises(ValueError, match=match):
        validate(make(overrides))


@pytest.mark.parametrize(
    ("threshold", "methods", "learned", "tag"),
    [("0.5", "tgr", "false", ",threshold=0.5"), ("0.25", "gt+tgr_i", "false", ",threshold=0.25"),
     ("null", "tgr", "false", ""), ("0.5", "sqil", "false", ""),
     ("0.5", "gt+bc+constant+gt_demos", "false", ""), ("0.5", "gt", "true", ",threshold=0.5"),
     ("0.5", "sqil", "true", "")],
)  # fmt: skip
def test_a_thresholded_job_is_a_folder_of_its_own(threshold, methods, learned, tag):
    """run_name's ``srl_relabel``: a job whose relabelling thresholds a method is named so
    (its records then sit beside the R ones); BC and {0, 1} rewards take no threshold, GT
    learned as a classifier does. The name agrees with what the relabel stage applies."""
    args = ",".join((threshold, methods, learned))
    node = OmegaConf.create({"name": "${srl_relabel:" + args + "}"})
    assert node.name == tag
    value = None if threshold == "null" else float(threshold)
    applied = {
        RewardConfig(method=m, threshold=value, learned=learned == "true").relabel_threshold
        for m in methods.split("+")
        if m != "bc"
    }
    assert (tag != "") == (applied != {None})
