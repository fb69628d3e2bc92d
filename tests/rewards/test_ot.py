"""OT labelling (srl.rewards.ot): the transport rewards, the leave-one-out choice of
demonstration, bad input, and the lookup model on the toy dataset."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from srl.rewards import RewardConfig, make_reward_method
from srl.rewards.methods import validation_quality
from srl.rewards.models import load_reward_model
from srl.rewards.ot import StepLookupReward, ot_rewards, transport_rewards
from srl.rewards.transform import RewardRelabel

RNG = np.random.default_rng(0)


def test_an_episode_that_retraces_a_demonstration_gets_high_rewards_and_a_stranger_low():
    v = RNG.normal(size=6)
    demo = v + 0.1 * RNG.normal(size=(20, 6))
    same = demo + 0.01 * RNG.normal(size=demo.shape)
    stranger = -v + 0.1 * RNG.normal(size=(15, 6))  # every row points the other way: cost ~2
    near = transport_rewards(same, demo, reg=0.05, beta=5.0)
    far = transport_rewards(stranger, demo, reg=0.05, beta=5.0)
    assert near.shape == (20,) and far.shape == (15,)
    assert near.min() > 0.5 and far.max() < 0.01
    assert np.all((0 < far) & (far <= 1)) and np.all((0 < near) & (near <= 1))


def test_one_step_episodes_and_demonstrations_are_transported():
    r = transport_rewards(RNG.normal(size=(1, 4)), RNG.normal(size=(7, 4)), reg=0.05, beta=5.0)
    assert r.shape == (1,) and 0 < r[0] <= 1


def test_each_episode_takes_its_best_demonstration_but_never_itself():
    v = RNG.normal(size=5)
    base = v + 0.1 * RNG.normal(size=(10, 5))
    episodes = [base, base + 0.01 * RNG.normal(size=base.shape),
                -v + 0.1 * RNG.normal(size=(8, 5)), RNG.normal(size=(6, 5))]  # fmt: skip
    rows = np.concatenate(episodes)
    lengths = [len(e) for e in episodes]
    starts = list(np.cumsum([0, *lengths[:-1]]))
    out = ot_rewards(rows, starts, lengths, demos=[0, 1, 2])
    seg = [out[s : s + n] for s, n in zip(starts, lengths)]
    # 0 and 1 retrace each other; each is compared with the other, not with itself
    assert seg[0].mean() > 0.5 and seg[1].mean() > 0.5
    # 2 points away from 0 and 1: its best other demonstration is still far
    assert seg[2].mean() < seg[0].mean()
    again = ot_rewards(rows, starts, lengths, demos=[0, 2])
    # without 1, demo 0's only other demonstration is 2, the opposite of it
    assert again[: lengths[0]].mean() < 0.1


def test_ot_refuses_no_demonstration_and_a_lone_one():
    rows, starts, lengths = RNG.normal(size=(8, 3)), [0, 4], [4, 4]
    with pytest.raises(ValueError, match="D_E is empty"):
        ot_rewards(rows, starts, lengths, demos=[])
    with pytest.raises(ValueError, match="episode 0 is the only demonstration.*at least two"):
        ot_rewards(rows, starts, lengths, demos=[0])


@pytest.mark.parametrize(
    ("option", "value", "match"),
    [("ot_reg", 0.0, "reward.ot_reg must be a positive"), ("ot_beta", -1.0, "reward.ot_beta"),
     ("ot_demos", 0, "reward.ot_demos must be >= 1")],
)  # fmt: skip
def test_bad_ot_options_are_refused(option, value, match):
    with pytest.raises(ValueError, match=match):
        RewardConfig(method="ot", **{option: value})


def test_the_ot_method_labels_every_row_of_the_dataset_and_saves(toy, tmp_path):
    method = make_reward_method(RewardConfig(method="ot", ot_demos=3), progress=False, seed=1)
    model = method.fit(toy)
    assert isinstance(model, StepLookupReward) and len(method.compared) == 3
    assert set(method.compared) <= set(toy.demos.tolist())
    n = len(toy.dataset)
    assert model.values.shape == (n,) and bool(((model.values > 0) & (model.values <= 1)).all())
    quality = validation_quality(RewardRelabel(model), toy)
    assert 0.0 <= quality.auc_pr <= 1.0
    # a row is looked up by its episode and step
    starts = toy.dataset.episodes.get("start").reshape(-1)
    td = TensorDict({"episode": torch.tensor([2, 2]), "step_count": torch.tensor([0, 3])}, [2])
    expected = model.values[[int(starts[2]), int(starts[2]) + 3]]
    assert torch.equal(model(td).reshape(-1), expected)
    # saved and loaded (weights only) it gives the same table
    model.save(tmp_path / "ot.pt")
    loaded = load_reward_model(tmp_path / "ot.pt")
    assert torch.equal(loaded(td), model(td))
    # a row of another dataset is refused, not read from the wrong place
    with pytest.raises(ValueError, match="outside the dataset its table was made on"):
        model(TensorDict({"episode": torch.tensor([2]), "step_count": torch.tensor([99])}, [1]))


def test_the_ot_method_refuses_timestep_supervision(toy_timestep):
    with pytest.raises(ValueError, match="reward=ot needs supervision=episode"):
        make_reward_method(RewardConfig(method="ot")).fit(toy_timestep)


def test_a_small_regularisation_falls_back_to_the_log_domain_and_stays_finite():
    v = RNG.normal(size=4)
    demo, episode = v + 0.1 * RNG.normal(size=(9, 4)), -v + 0.1 * RNG.normal(size=(5, 4))
    r = transport_rewards(episode, demo, reg=1e-4, beta=5.0)  # exp(-2 / 1e-4) underflows
    assert np.all(np.isfinite(r)) and r.max() < 0.01
