"""The behaviour mix: deterministic episodes, executed = logged actions, pushes, schedule."""

from __future__ import annotations

import dataclasses
import functools
import pickle

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from srl.data.behaviour import (
    BEHAVIOUR_KEYS,
    VARIANT_IDS,
    VARIANTS,
    BehaviourCode,
    BehaviourConfig,
    BehaviourMix,
    BehaviourPolicy,
    Push,
    draw_plan,
    variants_for,
)
from srl.envs import TASKS, make_env


def _env(task, env_seed=None, max_steps=400, **mix):
    """A features env running ``BehaviourMix(task, **mix)``."""
    mix = {"seed": 0, "total_episodes": 10, **mix}
    return make_env(
        task,
        obs="features",
        seed=env_seed,
        max_steps=max_steps,
        behaviour=BehaviourMix(task, **mix),
    )


class _Forced(BehaviourMix):
    """A mix whose plans are overridden field by field (variant params drawn afresh)."""

    def __init__(self, task, *, variant=None, **overrides):
        super().__init__(task, seed=0, total_episodes=10)
        self.variant, self.overrides = variant, overrides

    def plan(self, episode):
        plan = super().plan(episode)
        if self.variant is not None:
            v = VARIANTS[self.variant]
            params = {k: float(x) for k, x in v.draw(np.random.default_rng(episode), 0.0).items()}
            plan = dataclasses.replace(plan, variant=v.name, group=v.group, params=params)
        return dataclasses.replace(plan, **self.overrides)


def _rollout(mix, steps, task="box"):
    env = make_env(task, obs="features", behaviour=mix)
    return env, env.rollout(steps, BehaviourPolicy(), break_when_any_done=False)


def _episodes(env, count, steps=60):
    return [env.rollout(steps, BehaviourPolicy()) for _ in range(count)]


def test_episode_is_a_function_of_seed_and_index_whatever_ran_before():
    # One env runs episodes 3, 4, 5; another starts at 5 (with another env seed); a third
    # runs 1 then 5.
    serial = _episodes(_env("box", seed=7, total_episodes=8, first_episode=3), 3)
    direct = _episodes(_env("box", 123, seed=7, total_episodes=8, first_episode=5), 1)[0]
    strided = _episodes(_env("box", seed=7, total_episodes=8, first_episode=1, stride=4), 2)
    assert [int(td["behaviour_episode"][0]) for td in serial] == [3, 4, 5]
    assert [int(td["behaviour_episode"][0]) for td in strided] == [1, 5]
    for other in (direct, strided[1]):
        for key in ("features", "proprio", "action", "expert_action", "behaviour_code"):
            torch.testing.assert_close(other[key], serial[2][key], rtol=0, atol=0)
    # A different dataset seed gives a different episode 5.
    other_seed = _episodes(_env("box", seed=8, total_episodes=8, first_episode=5), 1)[0]
    assert not torch.equal(other_seed["features"], serial[2]["features"])


def test_a_reset_without_steps_replays_the_same_index():
    env = _env("lift", first_episode=2, stride=3)
    mix = env.behaviour
    env.reset()
    env.reset()
    assert mix.current.episode == 2
    env.rollout(2, BehaviourPolicy())
    env.reset()
    assert mix.current.episode == 5
    mix.seek(9)
    env.reset()
    assert mix.current.episode == 9


def test_specs_pass_and_the_executed_action_is_the_behaviour_action():
    env = _env("slide")
    check_env_specs(env)
    td = env.rollout(40, BehaviourPolicy())
    assert set(BEHAVIOUR_KEYS) <= set(td.keys())
    assert torch.equal(td["action"], td["behaviour_action"])
    assert (td["action"].abs() <= env.action_spec.space.high).all()


def test_policy_without_the_mix_says_what_to_do():
    env = make_env("lift", obs="features", expert=True)
    with pytest.raises(KeyError, match="behaviour=BehaviourMix"):
        BehaviourPolicy()(env.reset())


def _displacements(push: Push, steps: int = 15):
    """(prop, pinch-site) displacements over ``steps`` with the arm stalled: without, with."""
    out = []
    for pushes in ((), (push,)):
        mix = _Forced(
            "box", variant="stall", params={"start": 0.0}, pushes=pushes, pauses=(), noise=0.0
        )
        _, td = _rollout(mix, steps)
        features, proprio = td["next", "features"], td["next", "proprio"]
        prop = (features[-1, :3] - features[0, :3]).norm()
        tcp = (proprio[-1, 24:27] - proprio[0, 24:27]).norm()
        out.append((float(prop), float(tcp), td["behaviour_push"].squeeze(-1)))
    return out


def test_pushes_move_the_prop_and_the_arm_and_are_logged():
    right, left = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    (prop0, _, _), (prop1, _, flags) = _displacements(Push(0, 2, "prop", 0.0, right, 12.0))
    assert prop0 < 0.005 and prop1 > 0.02
    assert flags[:2].all() and not flags[2:].any()
    (_, tcp0, _), (_, tcp1, flags) = _displacements(Push(2, 3, "arm", 0.0, left, 150.0))
    assert tcp0 < 0.01 and tcp1 > tcp0 + 0.01
    assert flags[2:5].all() and flags.sum() == 3


def test_action_noise_is_at_most_five_percent_of_the_bound():
    with pytest.raises(ValueError, match=r"noise must be two numbers in \[0.0, 0.05\]"):
        BehaviourConfig(noise=(0.1, 0.01))
    mix = _Forced("lift", variant="expert", pushes=(), pauses=(), noise=0.05)
    env, td = _rollout(mix, 60, task="lift")
    high = env.action_spec.space.high
    deviation = (td["behaviour_action"] - td["expert_action"]) / high
    inside = (td["behaviour_action"].abs() < high * 0.999).all(-1)  # not clipped
    assert (td["behaviour_code"] == BehaviourCode.SCRIPTED).all()
    assert 0.04 < deviation[inside].std() < 0.06


_OVERRIDES = {
    "stall": (BehaviourCode.STALL, {"start": 5.0}),
    "random": (BehaviourCode.RANDOM, {"start": 5.0, "length": 20.0}),
    "slow": (BehaviourCode.SLOW, {"scale": 0.4}),
}


@pytest.mark.parametrize("variant", sorted(_OVERRIDES))
def test_step_overrides_are_logged_with_their_code(variant):
    code, params = _OVERRIDES[variant]
    mix = _Forced("lift", variant=variant, params=params, pushes=(), pauses=((30, 5),), noise=0.0)
    _, td = _rollout(mix, 40, task="lift")
    codes, action, expert = td["behaviour_code"].squeeze(-1), td["action"], td["expert_action"]
    if variant == "stall":
        assert (codes[5:30] == code).all() and (action[5:30, :6] == 0).all()
    elif variant == "random":
        assert (codes[5:25] == code).all() and (codes[:5] == BehaviourCode.SCRIPTED).all()
        assert not torch.allclose(action[5:25], expert[5:25], atol=0.05)
    else:
        torch.testing.assert_close(action[:30, :6], 0.4 * expert[:30, :6])
    assert (codes[30:35] == BehaviourCode.PAUSE).all() and (action[30:35, :6] == 0).all()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_applicable_variant_runs_on_the_tasks_expert(task):
    env = _env(task)
    for name in variants_for(task):
        env.behaviour = _Forced(task, variant=name, noise=0.0)
        td = env.rollout(8, BehaviourPolicy())
        assert (td["behaviour_variant"] == VARIANT_IDS[name]).all()
        if VARIANTS[name].program is not None:  # a private expert, not the env's
            assert env.behaviour._run.program is not env.expert


def _share(plans, test) -> float:
    return float(np.mean([test(p) for p in plans]))


def test_schedule_gets_better_with_progress():
    config, total = BehaviourConfig(), 2000
    plans = [draw_plan("box", k, seed=0, total_episodes=total, config=config) for k in range(total)]
    early, late = plans[: total // 4], plans[-total // 4 :]

    def group_share(plans, group):
        return _share(plans, lambda p: p.group == group)

    assert group_share(early, "failure") > group_share(late, "failure") + 0.3
    assert group_share(early, "expert") + 0.3 < group_share(late, "expert")
    assert _share(early, lambda p: len(p.pushes)) > _share(late, lambda p: len(p.pushes))
    assert max(p.noise for p in early) <= 0.05
    assert max(p.noise for p in late) < min(p.noise for p in early)
    # The expected success moves across the band: about 30% early, 70% late.
    for window, target in ((plans[:100], 0.3), (plans[-100:], 0.7)):
        ok = 1 - _share(window, lambda p: p.group == "failure")
        assert abs(ok * config.ok_success - target) < 0.1


def test_variants_apply_only_where_they_make_sense():
    def drawn(task):
        config = BehaviourConfig()
        return {
            draw_plan(task, k, seed=0, total_episodes=300, config=config).variant
            for k in range(300)
        }

    slide, lift = drawn("slide"), drawn("lift")
    assert slide <= set(variants_for("slide")) and "high_grasp" not in slide
    assert "wrong_target" in slide and "wrong_target" not in lift and "early_release" in lift
    plan = draw_plan("lift", 3, seed=0, total_episodes=10, config=BehaviourConfig())
    assert plan == draw_plan("lift", 3, seed=0, total_episodes=10, config=BehaviourConfig())
    assert plan.as_dict()["variant"] == plan.variant


def test_a_mix_for_another_task_is_refused():
    with pytest.raises(ValueError, match="BehaviourMix for 'box' attached to a 'lift' env"):
        make_env("lift", obs="features", behaviour=BehaviourMix("box", seed=0, total_episodes=3))


def test_the_mix_pickles_before_it_is_bound():
    mix = BehaviourMix("box", seed=3, total_episodes=10, first_episode=1, stride=2)
    clone = pickle.loads(pickle.dumps(mix))
    assert clone.plan(5) == mix.plan(5)


@pytest.mark.slow
def test_worker_w_of_n_generates_its_indices_in_a_multiprocess_collector():
    from torchrl.collectors import MultiSyncCollector

    def env_fn(worker):
        mix = BehaviourMix("lift", seed=0, total_episodes=10, first_episode=worker, stride=2)
        return functools.partial(make_env, "lift", obs="features", max_steps=30, behaviour=mix)

    collector = MultiSyncCollector(
        [env_fn(0), env_fn(1)], BehaviourPolicy(), frames_per_batch=200, total_frames=200,
        cat_results="stack",
    )  # fmt: skip
    try:
        (batch,) = list(collector)
    finally:
        collector.shutdown()
    episodes = batch["behaviour_episode"].squeeze(-1)  # (workers, steps)
    assert set(episodes[0].tolist()) == {0, 2, 4, 6} and set(episodes[1].tolist()) == {1, 3, 5, 7}
    assert torch.equal(batch["action"], batch["behaviour_action"])
    # Episode 2, generated alone in this process, is worker 0's episode 2.
    alone = _episodes(_env("lift", max_steps=30, first_episode=2), 1, 30)[0]
    worker = batch["features"][0][episodes[0] == 2]
    torch.testing.assert_close(worker, alone["features"], rtol=0, atol=0)
