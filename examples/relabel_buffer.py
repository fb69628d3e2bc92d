"""Relabel another TorchRL project's replay buffer with a saved srl reward model.

All this needs from srl is ``RewardRelabel``: it loads a model written by ``srl-reward``
(``<run dir>/reward_model.pt``, weights-only ``torch.load``) and writes
``("next", "reward")`` on sampled batches, on a whole storage, or on an env.

    python examples/relabel_buffer.py --model runs/reward/.../reward_model.pt --env-task lift
    python examples/relabel_buffer.py            # makes an untrained lift features model first

docs/relabel_guide.md explains each use and the saved file.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from srl.rewards import RewardRelabel

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--model", default=None, help="a reward_model.pt from srl-reward")
p.add_argument("--transitions", type=int, default=1000)
p.add_argument("--threshold", type=float, default=None, help="write {0, 1} = [R >= threshold]")
p.add_argument("--env-task", default=None, help="also roll out this task's env with the reward")
args = p.parse_args()

if args.model is None:  # stand-in for a trained model: the same file format, untrained
    from srl.rewards import NetReward

    args.model = str(Path(tempfile.mkdtemp()) / "reward_model.pt")
    RewardRelabel(NetReward("features", features_dim=22)).save(args.model)

relabel = RewardRelabel.load(args.model, threshold=args.threshold)
print("the model reads:", relabel.model.expected())

# Some other project's transitions, in TorchRL's layout: obs at the root and under "next".
n = args.transitions
specs = relabel.model.input_specs  # {("next", key): (shape, dtype)}
obs = {}
for (_, key), (shape, dtype) in specs.items():
    if dtype == torch.uint8:
        obs[key] = torch.randint(0, 256, (n + 1, *shape), dtype=torch.uint8)
    else:
        obs[key] = torch.randn(n + 1, *shape)
data = TensorDict(
    {**{k: v[:-1] for k, v in obs.items()}, "action": torch.rand(n, 9) * 2 - 1,
     "next": {**{k: v[1:] for k, v in obs.items()}, "reward": torch.zeros(n, 1),
              "done": torch.zeros(n, 1, dtype=torch.bool)}},
    batch_size=[n],
)  # fmt: skip
rb = TensorDictReplayBuffer(storage=LazyTensorStorage(n), batch_size=256)
rb.extend(data)

# 1. On sampled batches: the storage keeps its rewards, every batch gets the model's.
rb.append_transform(relabel)
batch = rb.sample()
print(f"sampled batch: reward mean {batch['next', 'reward'].mean():.4f}, "
      f"original kept under ('next', 'reward_original'): {batch['next', 'reward_original'].mean():.4f}")  # fmt: skip

# 2. The whole storage once, in no-grad chunks, written in place.
rewards = relabel.relabel(rb, batch_size=4096, write=True)  # (n, 1)
stored = rb.storage.get(slice(None))
print(f"whole storage: {rewards.shape[0]} rewards, stored == returned: "
      f"{torch.equal(stored['next', 'reward'], rewards)}")  # fmt: skip

# 3. On an env: each step's reward is R of the next observation, the env's own reward moves
#    to ("next", "reward_original"). The model must read what the env emits (its obs, sizes).
if args.env_task is not None:
    from torchrl.envs import TransformedEnv

    from srl.envs import make_env

    obs = "pixels" if ("next", "pixels_front") in specs else "features"
    env = TransformedEnv(make_env(args.env_task, obs=obs, seed=0), relabel)
    with torch.no_grad():
        td = env.rollout(50)  # random actions
    print(f"env {args.env_task}: {td.shape[0]} steps, model reward mean "
          f"{td['next', 'reward'].mean():.4f}, env reward sum {td['next', 'reward_original'].sum():.0f}")  # fmt: skip
    env.close()
