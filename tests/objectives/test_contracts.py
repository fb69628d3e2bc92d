"""CRRLoss, D4PGLoss and BCLoss against TorchRL's loss contracts (``test/objectives/``).

As TorchRL's own loss tests check theirs: ``reduction``, the keys (``set_keys``,
``in_keys`` that suffice to run), a batch left as it was but for ``td_error``, a
prioritized replay buffer (priorities written, ``priority_weight`` honoured),
``state_dict``, deep copies, ``reset_parameters_recursive``, calls without a
TensorDict, and a vmapped ensemble that equals a plain loop.
"""

from __future__ import annotations

import functools
from copy import deepcopy
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from tensordict import TensorDict, assert_allclose_td
from tensordict.nn import ProbabilisticTensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer
from torchrl.objectives import BCLoss as TorchRLBCLoss
from torchrl.objectives import SoftUpdate

from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import (
    ActorPolicy,
    BCLoss,
    CriticWeightedPolicy,
    CRRConfig,
    CRRLoss,
    D4PGConfig,
    D4PGLoss,
)

CONF = Path(__file__).resolve().parents[2] / "conf" / "agent"
OBS = ["features", "proprio"]
FEATURES, PROPRIO, ACTION = 5, 36, 9
KINDS = ["crr", "crr_mc", "d4pg", "bc"]
ACTOR_CRITIC = ["crr", "crr_mc", "d4pg"]


def agent_loss_config(name: str) -> dict:
    """The ``loss`` node of ``conf/agent/<name>.yaml``: the settings ``agent=<name>`` trains with."""
    return yaml.safe_load((CONF / f"{name}.yaml").read_text())["loss"]


def batch(n: int = 6, *, seed: int = 0) -> TensorDict:
    """Transitions with every key any of the losses reads (``return_to_go`` included)."""
    g = torch.Generator().manual_seed(seed)
    obs = lambda: {
        "features": torch.randn(n, FEATURES, generator=g),
        "proprio": torch.randn(n, PROPRIO, generator=g),
    }
    return TensorDict(
        {
            **obs(),
            "action": torch.rand(n, ACTION, generator=g) * 2 - 1,
            "return_to_go": torch.rand(n, 1, generator=g) * 3,
            "next": {
                **obs(),
                "reward": torch.rand(n, 1, generator=g),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        batch_size=[n],
    )


def make_loss(
    kind: str,
    *,
    encoder: bool = False,
    head: str | None = None,
    seed: int = 0,
    config: dict | None = None,
    **kwargs,
):
    """A small loss of ``kind`` on features, with or without a shared encoder.

    ``crr`` and ``crr_mc`` take their ``CRRConfig`` from the agent's yaml; ``head``
    defaults to the agent's critic (categorical for both CRRs and D4PG).
    """
    torch.manual_seed(seed)
    embed = 16
    enc = make_encoder("features", features_dim=FEATURES, embed_dim=embed, hidden_dims=(16,))
    in_keys = {} if encoder else {"in_keys": OBS}
    width = embed if encoder else FEATURES + PROPRIO
    actor = make_actor(width, -torch.ones(ACTION), torch.ones(ACTION), hidden_dims=(16,), **in_keys)
    enc_kw = {"encoder_network": enc} if encoder else {}
    if kind == "bc":
        return BCLoss(actor, **enc_kw, **kwargs)
    head = head or "categorical"
    atoms = {"num_atoms": 5, "v_min": 0.0, "v_max": 4.0} if head == "categorical" else {}
    critic = make_critic(width, ACTION, head=head, hidden_dims=(16,), **atoms, **in_keys)
    if kind == "d4pg":
        loss = D4PGLoss(actor, critic, **enc_kw, config=D4PGConfig(**(config or {})), **kwargs)
    else:
        options = {**agent_loss_config(kind), **(config or {})}
        loss = CRRLoss(actor, critic, **enc_kw, config=CRRConfig(**options), **kwargs)
    loss.make_value_estimator(gamma=0.9)
    SoftUpdate(loss, tau=0.1)
    return loss


def run(loss, data: TensorDict, seed: int = 1) -> TensorDict:
    torch.manual_seed(seed)
    return loss(data)


def loss_keys(out: TensorDict) -> list[str]:
    return [k for k in out.keys() if k.startswith("loss_")]


# --- reduction ---


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("reduction", [None, "none", "mean", "sum"])
def test_reduction(kind, reduction):
    """TorchRL's ``test_*_reduction``: per-sample losses with ``"none"``, scalars otherwise,
    and ``"none"``'s samples average to ``"mean"`` and add up to ``"sum"``."""
    data = batch()
    out = run(make_loss(kind, reduction=reduction), data.clone())
    mean = run(make_loss(kind), data.clone())
    assert loss_keys(out)
    for key in out.keys():
        if key.startswith("loss_") and reduction == "none":
            assert out[key].shape == data.shape, key
            torch.testing.assert_close(out[key].mean(), mean[key])
        else:  # logged entries stay batch means whatever the reduction
            assert out[key].shape == torch.Size([]), key
            scale = len(data) if key.startswith("loss_") and reduction == "sum" else 1
            torch.testing.assert_close(out[key], mean[key] * scale)


def test_an_unknown_reduction_is_refused_by_name():
    with pytest.raises(ValueError, match="reduction='avg' is not allowed; choose one of: mean"):
        make_loss("crr", reduction="avg")


def test_bc_is_torchrls_bc_with_its_reduction_and_loss_function():
    """Without an encoder ``BCLoss`` computes what TorchRL's does, for every option it has."""
    data = batch()
    for options in ({}, {"reduction": "sum"}, {"reduction": "none"}, {"loss_function": "l2"},
                    {"loss_function": "l1", "reduction": "none"}):  # fmt: skip
        ours = make_loss("bc", **options)
        theirs = TorchRLBCLoss(ours.actor_network, **options)
        torch.testing.assert_close(run(ours, data)["loss_bc"], run(theirs, data)["loss_bc"])
    assert make_loss("bc", reduction="none")(data)["loss_bc"].shape == data.shape
    with pytest.raises(ValueError, match="Unsupported loss_function"):
        make_loss("bc", loss_function="huber")(data)


def test_bc_with_an_encoder_takes_the_options_too():
    data = batch()
    ours = make_loss("bc", encoder=True, loss_function="l2", reduction="none")
    assert isinstance(ours.actor_network, ProbabilisticTensorDictSequential)
    theirs = TorchRLBCLoss(ours.actor_network, loss_function="l2", reduction="none")
    out = run(ours, data)["loss_bc"]
    assert out.shape == (6, ACTION)  # l2 is elementwise: TorchRL does not sum it over actions
    torch.testing.assert_close(out, run(theirs, data)["loss_bc"])
    out.mean().backward()
    assert all(p.grad is not None for p in ours.parameters())


# --- keys ---


@pytest.mark.parametrize("kind", ACTOR_CRITIC)
def test_tensordict_keys(kind):
    """TorchRL's ``tensordict_keys_test``: unknown keys refused, defaults, each key settable."""
    loss = make_loss(kind)
    defaults = {
        "action": "action",
        "value": "state_value",
        "state_action_value": "state_action_value",
        "state_action_value_logits": "state_action_value_logits",
        "reward": "reward",
        "done": "done",
        "terminated": "terminated",
        "return_to_go": "return_to_go",
        "priority": "td_error",
        "priority_weight": "priority_weight",
    }
    with pytest.raises(ValueError):
        deepcopy(loss).set_keys(unknown_key="test2")
    for key, value in defaults.items():
        assert getattr(loss.tensor_keys, key) == value
    for key in defaults:
        copy = deepcopy(loss)
        copy.set_keys(**{key: "test1"})
        assert getattr(copy.tensor_keys, key) == "test1"


@pytest.mark.parametrize(
    ("kind", "config"),
    [
        ("crr", {}),
        ("crr_mc", {}),  # advantage_q=return and return_weight=1
        ("crr", {"advantage_q": "return"}),
        ("crr", {"return_weight": 0.5}),
        ("d4pg", {}),
        ("d4pg", {"return_weight": 1.0}),
        ("bc", None),
    ],
)
def test_in_keys_are_what_it_reads(kind, config):
    """TorchRL's ``test_*_tensordict_run``: a batch cut down to ``loss.in_keys`` runs."""
    loss = make_loss(kind, config=config) if config is not None else make_loss(kind)
    data = batch()
    needs = getattr(loss, "needs_return_to_go", False)
    assert ("return_to_go" in loss.in_keys) == needs
    out = run(loss, data.select(*loss.in_keys))
    assert all(torch.isfinite(out[k]) for k in loss_keys(out))


def test_set_keys_moves_return_to_go_in_in_keys():
    loss = make_loss("crr_mc")
    assert "return_to_go" in loss.in_keys
    loss.set_keys(return_to_go="rtg")
    assert "rtg" in loss.in_keys and "return_to_go" not in loss.in_keys
    data = batch().rename_key_("return_to_go", "rtg")
    run(loss, data.select(*loss.in_keys))


# --- the caller's batch ---


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("encoder", [False, True])
def test_the_batch_is_left_as_it_was_but_for_td_error(kind, encoder):
    """TorchRL's ``_check_td_steady``, and no new entries either (``loc``, ``scale``, ...)."""
    data = batch()
    before = data.clone()
    run(make_loss(kind, encoder=encoder), data)
    added = {"td_error"} if kind != "bc" else set()
    assert set(data.keys(True)) == set(before.keys(True)) | added
    assert_allclose_td(data.exclude(*added), before)


@pytest.mark.parametrize("kind", ACTOR_CRITIC)
def test_policies_write_only_the_action(kind):
    loss = make_loss(kind)
    policies = [ActorPolicy(loss)]
    if kind != "d4pg":
        policies.append(CriticWeightedPolicy(loss))
    for policy in policies:
        obs = batch().select(*OBS)
        out = policy(obs)
        assert set(out.keys()) == {*OBS, "action"}, type(policy).__name__


# --- prioritized replay ---


class FlatTree:
    """A pure-torch stand-in for TorchRL's C++ sum/min segment trees: the same calls, O(n).

    ``torchrl._torchrl`` holds the trees; where that extension does not load against the
    installed torch (an ABI mismatch), the tests swap this in so that TorchRL's own
    ``PrioritizedSampler`` (its IS weights and priority updates) still runs.
    """

    def __init__(self, capacity: int, kind: str, dtype: torch.dtype) -> None:
        self.kind = kind
        neutral = 0.0 if kind == "sum" else float("inf")
        self.values = torch.full((capacity,), neutral, dtype=dtype)

    def __getitem__(self, index):
        return self.values[torch.as_tensor(index, dtype=torch.long)].clone()

    def __setitem__(self, index, value) -> None:
        self.values[torch.as_tensor(index, dtype=torch.long)] = torch.as_tensor(
            value, dtype=self.values.dtype
        )

    def query(self, left: int, right: int) -> float:
        part = self.values[int(left) : int(right)]
        return float(part.sum() if self.kind == "sum" else part.min())

    def scan_lower_bound(self, mass) -> torch.Tensor:
        """The first index whose prefix sum exceeds each ``mass``."""
        cumsum = self.values.double().cumsum(0)
        mass = torch.as_tensor(mass, dtype=torch.float64)
        return torch.searchsorted(cumsum, mass, right=True).clamp_max(len(self.values) - 1)


@pytest.fixture
def segment_trees(monkeypatch):
    """TorchRL's segment trees, or :class:`FlatTree` where its C++ extension does not load."""
    from torchrl.data.replay_buffers.samplers import prioritized

    if prioritized.SumSegmentTreeFp32 is None:
        for precision, dtype in (("Fp32", torch.float32), ("Fp64", torch.float64)):
            for kind in ("Sum", "Min"):
                tree = functools.partial(FlatTree, kind=kind.lower(), dtype=dtype)
                monkeypatch.setattr(prioritized, f"{kind}SegmentTree{precision}", tree)
    np.random.seed(0)  # the sampler draws its masses with numpy


def prioritized_buffer(size: int = 32) -> TensorDictPrioritizedReplayBuffer:
    rb = TensorDictPrioritizedReplayBuffer(
        alpha=0.7, beta=0.9, storage=LazyTensorStorage(size), batch_size=16,
        priority_key="td_error",
    )  # fmt: skip
    rb.extend(batch(size, seed=3))
    return rb


@pytest.mark.parametrize("kind", ACTOR_CRITIC)
@pytest.mark.parametrize("head", ["scalar", "categorical"])
def test_prioritized_replay_buffer(kind, head, segment_trees):
    """TorchRL's ``test_*_prioritized_weights``: ``td_error`` updates the buffer's priorities
    and the IS weights it then samples weight every loss term."""
    loss = make_loss(kind, head=head)
    rb = prioritized_buffer()
    first = rb.sample()
    run(loss, first)
    td_error = first["td_error"]
    assert td_error.shape == (16,) and not td_error.requires_grad
    assert (td_error >= 0).all() and td_error.std() > 0
    # one critic: the priority is that sample's critic loss (squared TD error or cross-entropy)
    per_sample = run(make_loss(kind, head=head, reduction="none"), first.exclude("priority_weight"))
    torch.testing.assert_close(td_error, per_sample["loss_qvalue"].detach())
    rb.update_tensordict_priority(first)

    second = rb.sample()
    weights = second["priority_weight"]
    assert weights.std() > 1e-5
    weighted = run(loss, second.clone())
    plain = run(make_loss(kind, head=head, reduction="none"), second.exclude("priority_weight"))
    for key in loss_keys(weighted):
        expected = (plain[key] * weights).sum() / weights.sum()
        torch.testing.assert_close(weighted[key], expected)
        assert not torch.allclose(weighted[key], plain[key].mean()), key
    ignored = run(make_loss(kind, head=head, use_prioritized_weights=False), second.clone())
    for key in loss_keys(ignored):
        torch.testing.assert_close(ignored[key], plain[key].mean())


def test_set_keys_moves_the_priorities():
    loss = make_loss("d4pg")
    loss.set_keys(priority="prio", priority_weight="is_weight")
    data = batch()
    data["is_weight"] = torch.linspace(0.1, 1.0, 6)
    out = run(loss, data)
    assert "prio" in data.keys() and "td_error" not in data.keys()
    plain = run(make_loss("d4pg"), batch())
    assert not torch.allclose(out["loss_qvalue"], plain["loss_qvalue"])  # the weights read


def test_ensemble_priority_is_the_largest_member_error():
    """As TorchRL's TD3: ``td_error`` is the largest member's squared error, the loss their sum."""
    loss = make_loss("crr", head="scalar", config={"num_qvalue_nets": 2}, reduction="none")
    data = batch()
    data["next", "terminated"] = torch.ones(6, 1, dtype=torch.bool)  # y = r: no sampled a'
    out = run(loss, data)
    with torch.no_grad():
        q = loss._q(data, data["action"], loss.qvalue_network_params)  # (K, B)
    errors = (q - data["next", "reward"].squeeze(-1)).pow(2)  # (K, B)
    torch.testing.assert_close(data["td_error"], errors.amax(0))
    torch.testing.assert_close(out["loss_qvalue"].detach(), errors.sum(0))
    assert not torch.equal(errors[0], errors[1])


# --- state, copies, parameters, no-TensorDict calls, vmap ---


@pytest.mark.parametrize("kind", KINDS)
def test_state_dict_round_trip(kind):
    """A loss built with other weights and loaded from ``state_dict`` computes the same."""
    loss = make_loss(kind, encoder=True, seed=0)
    other = make_loss(kind, encoder=True, seed=1)
    data = batch()
    first = run(other, data.clone())
    other.load_state_dict(loss.state_dict())
    expected, got = run(loss, data.clone()), run(other, data.clone())
    for key in loss_keys(expected):
        torch.testing.assert_close(got[key], expected[key])
        assert not torch.equal(first[key], expected[key])


@pytest.mark.parametrize("kind", KINDS)
def test_deepcopy_computes_the_same_with_its_own_parameters(kind):
    loss = make_loss(kind, encoder=True)
    copy = deepcopy(loss)
    data = batch()
    expected = run(loss, data.clone())
    for key in loss_keys(expected):
        torch.testing.assert_close(run(copy, data.clone())[key], expected[key])
    with torch.no_grad():
        for p in copy.parameters():
            p.add_(1.0)
    again = run(loss, data.clone())
    for key in loss_keys(expected):
        torch.testing.assert_close(again[key], expected[key])


@pytest.mark.parametrize("kind", KINDS)
def test_reset_parameters_recursive(kind):
    """TorchRL's ``reset_parameters_recursive_test``: every parameter (targets too) moves;
    buffers (the C51 support, the encoder's normalisation) are not parameters."""
    loss = make_loss(kind, encoder=True, config={"num_qvalue_nets": 2} if kind != "bc" else None)
    sets = {}
    for net in ("actor_network", "qvalue_network", "encoder_network"):
        online = loss._modules.get(f"{net}_params")  # as TorchRL's test looks them up
        if online is None:
            continue
        keys = [k for k, v in online.items(True, True) if isinstance(v, nn.Parameter)]
        sets[net] = (online, keys)
        target = loss._modules.get(f"target_{net}_params")
        if target is not None:
            sets[f"target_{net}"] = (target, keys)
    assert len(sets) == (1 if kind == "bc" else 6)
    with torch.no_grad():
        for td, keys in sets.values():
            for key in keys:
                td.get(key).data.add_(1000.0)
    before = {name: td.data.clone() for name, (td, _) in sets.items()}
    loss.reset_parameters_recursive()
    for name, (td, keys) in sets.items():
        for key in keys:
            assert not torch.equal(td.get(key).data, before[name][key]), (name, key)


@pytest.mark.parametrize("kind", ACTOR_CRITIC)
def test_call_without_a_tensordict(kind):
    """TorchRL's ``test_*_notensordict``: keyword tensors in, the out_keys' tensors out."""
    loss = make_loss(kind)
    data = batch()
    kwargs = {"_".join(k) if isinstance(k, tuple) else k: data.get(k) for k in loss.in_keys}
    torch.manual_seed(1)
    values = loss(**kwargs)
    expected = run(loss, data.clone())
    assert len(values) == len(loss.out_keys)
    for key, value in zip(loss.out_keys, values):
        torch.testing.assert_close(value, expected[key])


@pytest.mark.parametrize("kind", ACTOR_CRITIC)
@pytest.mark.parametrize("head", ["scalar", "categorical"])
def test_vmapped_ensemble_equals_a_loop(kind, head):
    """TorchRL's ``test_*_deactivate_vmap``: the ensemble's vmap and a plain loop agree."""
    config = {"num_qvalue_nets": 3}
    data = batch()
    vmapped = run(make_loss(kind, head=head, config=config), data.clone())
    looped_loss = make_loss(kind, head=head, config=config, deactivate_vmap=True)
    looped = run(looped_loss, data.clone())
    assert_allclose_td(vmapped.exclude("td_error"), looped.exclude("td_error"))
    looped_loss.set_vmap_randomness("different")  # rebuilds the call, still a loop
    assert_allclose_td(run(looped_loss, data.clone()), looped)
