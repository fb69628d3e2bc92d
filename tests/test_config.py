"""Every combination of the Hydra groups composes and validates; bad values name the key."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

import srl.config  # noqa: F401  (registers the schemas)
from srl.config import validate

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
    assert options("obs") == ["both", "features", "pixels"]
    assert options("scale") == ["cpu", "paper", "quick", "tiny"]


@pytest.mark.parametrize(
    "task, obs, scale",
    list(itertools.product(options("task"), options("obs"), options("scale"))),
)
def test_every_combination_composes_and_validates(task, obs, scale):
    cfg = make([f"task={task}", f"obs={obs}", f"scale={scale}"])
    objects = validate(cfg)
    assert objects["task"].name == task
    assert objects["obs"].env == obs
    assert objects["scale"].name == scale
    assert cfg.demo.episodes == objects["scale"].demo_episodes


def test_wrong_type_fails_at_composition_naming_the_key():
    with pytest.raises(ConfigCompositionException, match="max_steps"):
        make(["task.max_steps=many"])


@pytest.mark.parametrize(
    "override, key",
    [
        ("obs.env=rgb", "obs.env"),
        ("agent.weight=softmax", "agent.weight"),
        ("scale.name=huge", "scale.name"),
        ("generate.backend=slurm", "generate.backend"),
        ("train.steps=many", "train.steps"),
        ("data.seed=x1", "data.seed"),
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


def test_validated_options_compare_and_print_as_their_strings():
    objects = validate(make(["obs=features", "agent.weight=binary"]))
    assert objects["obs"].policy == "features" and f"{objects['agent'].weight}" == "binary"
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


def test_reward_budget_takes_the_pixel_settings_for_pixel_nets_only():
    scale = validate(make(["scale=cpu"]))["scale"]
    assert scale.reward_pixel_steps is not None  # the cpu scale trains pixel nets on less
    assert scale.reward_budget("features") == (scale.reward_steps, scale.reward_batch)
    assert scale.reward_budget("pixels") == (scale.reward_pixel_steps, scale.reward_pixel_batch)
    paper = validate(make(["scale=paper"]))["scale"]  # null: the same as features
    assert paper.reward_budget("pixels") == paper.reward_budget("features")
    with pytest.raises(ValueError, match="scale.reward_pixel_batch must be >= 1"):
        validate(make(["scale.reward_pixel_batch=0"]))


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
