"""The solved rule and the two endings, on hand-written success sequences."""

from __future__ import annotations

import pytest

from srl.envs.success import SuccessTracker


def run(tracker, successes):
    return [tracker.update(s) for s in successes]


def test_solved_after_hold_and_terminated_steps_after_success_later():
    tracker = SuccessTracker(hold_steps=3, steps_after_success=20, max_steps=400)
    flags = run(tracker, [False] * 10 + [True] * 3)
    assert tracker.solved_at == 13
    assert not any(t or u for t, u in flags)
    flags = run(tracker, [True] * 19)
    assert not any(t for t, _ in flags)
    assert tracker.update(False) == (True, False)  # step 33 = 13 + 20, success or not
    assert tracker.step == 33


def test_a_flicker_shorter_than_the_hold_does_not_count():
    tracker = SuccessTracker(hold_steps=3, steps_after_success=20, max_steps=400)
    run(tracker, [True, True, False, True, True, False, True])
    assert not tracker.solved
    run(tracker, [True, True])
    assert tracker.solved_at == 9


def test_truncated_at_max_steps_when_never_solved():
    tracker = SuccessTracker(hold_steps=5, steps_after_success=20, max_steps=400)
    flags = run(tracker, [False] * 400)
    assert flags[-1] == (False, True)
    assert not any(t or u for t, u in flags[:-1])


def test_solved_too_late_to_terminate_is_truncated():
    tracker = SuccessTracker(hold_steps=1, steps_after_success=20, max_steps=400)
    flags = run(tracker, [False] * 390 + [True] * 10)
    assert tracker.solved_at == 391
    assert flags[-1] == (False, True)


def test_reset_clears_the_episode():
    tracker = SuccessTracker(hold_steps=1, steps_after_success=0, max_steps=10)
    assert tracker.update(True) == (True, False)
    tracker.reset()
    assert (tracker.step, tracker.solved_at) == (0, None)


@pytest.mark.parametrize(
    "kwargs, key",
    [({"hold_steps": 0}, "hold_steps"), ({"steps_after_success": -1}, "steps_after_success"),
     ({"max_steps": 0}, "max_steps"), ({"max_steps": 2.5}, "max_steps")],
)  # fmt: skip
def test_invalid_settings_name_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key):
        SuccessTracker(**kwargs)
