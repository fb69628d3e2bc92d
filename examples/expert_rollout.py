"""Roll out the scripted expert in a Jaco task and save what both cameras saw.

    python examples/expert_rollout.py --task slide --noise 0.1 --out slide.png

Builds the TorchRL env, acts with the expert (which runs inside the env and writes
`expert_action`), and reports whether the episode was solved and when.
"""

import argparse

import numpy as np
import torch
from PIL import Image

from srl.envs import ExpertPolicy, make_env

parser = argparse.ArgumentParser()
parser.add_argument("--task", default="box")
parser.add_argument("--noise", type=float, default=0.0)
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--out", default="rollout.png")
args = parser.parse_args()

env = make_env(args.task, obs="pixels", seed=args.seed, expert=True)
policy = ExpertPolicy(env.action_spec, noise=args.noise, seed=args.seed)
with torch.no_grad():
    td = env.rollout(400, policy)  # stops at termination (20 steps after solved) or 400

nxt = td["next"]
print(
    f"{args.task}: {td.shape[0]} steps, solved: {bool(nxt['solved'][-1])}, "
    f"solved at step {env.tracker.solved_at}, return {nxt['reward'].sum().item():.0f}"
)

# Eight frames over the episode: front camera on top, in-hand camera below.
steps = np.linspace(0, td.shape[0] - 1, 8).round().astype(int)
front = torch.cat([nxt["pixels_front"][t] for t in steps], dim=1)  # (64, 8*64, 3)
hand = torch.cat([nxt["pixels_hand"][t] for t in steps], dim=1)
Image.fromarray(torch.cat([front, hand], dim=0).numpy()).save(args.out)
print(f"wrote {args.out}")
env.close()
