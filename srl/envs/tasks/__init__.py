"""The task registry: srl's four paper tasks and two dm_control reference tasks.

Every entry says how to build the composer task, how to read its ground-truth success,
which props and goal points make up its ``features``, and which scripted expert solves it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from dm_control import composer, mjcf

from srl.envs.experts import factories


@dataclass(frozen=True)
class TaskSpec:
    """How srl drives one task.

    Attributes:
        name: the registry key.
        description: one line for docs and errors.
        build: returns a fresh ``composer.Task`` (cameras are added afterwards).
        success: ``(task, physics) -> bool``, the ground-truth success of a state.
        props: ``task -> entities`` whose poses go into ``features``.
        targets: ``(task, physics) -> (k, 3)`` goal points that go into ``features``.
        make_expert: ``composer.Environment -> Expert``.
        recompile_every_episode: whether the MJCF must be recompiled on reset (only when
            an episode adds or removes bodies).
    """

    name: str
    description: str
    build: Callable[[], composer.Task]
    success: Callable[[composer.Task, mjcf.Physics], bool]
    props: Callable[[composer.Task], Sequence[composer.Entity]]
    targets: Callable[[composer.Task, mjcf.Physics], np.ndarray]
    make_expert: Callable[[composer.Environment], object]
    recompile_every_episode: bool = False


def _custom(name: str, description: str, module: str, cls: str) -> TaskSpec:
    """A spec for a :class:`~srl.envs.tasks.base.JacoTask` subclass, imported lazily."""

    def build() -> composer.Task:
        import importlib

        return getattr(importlib.import_module(f"srl.envs.tasks.{module}"), cls)()

    return TaskSpec(
        name=name,
        description=description,
        build=build,
        success=lambda task, physics: task.success(physics),
        props=lambda task: task.props,
        targets=lambda task, physics: task.target_points(physics),
        make_expert=getattr(factories, name),
    )


def _builtin(name: str, description: str, registry_name: str, success, targets) -> TaskSpec:
    def build() -> composer.Task:
        from dm_control import manipulation  # noqa: F401  (fills the registry)
        from dm_control.manipulation.shared import registry

        return registry.get_constructor(registry_name)()

    return TaskSpec(
        name=name,
        description=description,
        build=build,
        success=success,
        props=lambda task: (task._prop,),
        targets=targets,
        make_expert=getattr(factories, name),
    )


def _reward_is_one(task, physics) -> bool:
    # dm_control's `rewards.tolerance` is exactly 1 inside its bounds.
    return bool(task.get_reward(physics) >= 1.0 - 1e-6)


TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
        _custom("box", "put a brick into an open box", "box", "PutInBox"),
        _custom(
            "insertion",
            "seat a Duplo brick's holes on another brick's studs",
            "insertion",
            "Insertion",
        ),  # fmt: skip
        _custom("slide", "push a puck onto a target disc without lifting it", "slide", "Slide"),
        _custom(
            "stack_banana", "rest a capsule banana on top of a box", "stack_banana", "StackBanana"
        ),  # fmt: skip
        _builtin(
            "lift",
            "lift a brick 30 cm (dm_control lift_brick)",
            "lift_brick_vision",
            _reward_is_one,
            lambda task, physics: np.array([[0.0, 0.0, task._target_height]]),
        ),  # fmt: skip
        _builtin(
            "place_cradle",
            "place a brick on a raised cradle, hand away (dm_control)",
            "place_cradle_vision",
            _reward_is_one,
            lambda task, physics: physics.bind(task._pedestal.target_site).xpos[None].copy(),
        ),  # fmt: skip
    )
}

#: The paper's four tasks, in its order.
PAPER_TASKS = ("box", "insertion", "slide", "stack_banana")


def get_task(name: str) -> TaskSpec:
    """Looks up a task, with the valid names in the error."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"Unknown task {name!r}. Choose one of: {', '.join(TASKS)}.") from None
