"""CRR on a relabelled features dataset, one page, top to bottom (no Trainer, no hooks).

    srl-generate task=lift obs=features scale=cpu     # data/lift-features-cpu-seed0
    srl-reward task=lift obs=features reward=gt       # a copy relabelled with the true reward
    python examples/train_crr.py --steps 20000 --eval-episodes 20 \
        --dataset "runs/reward/<run>/reward=gt,supervision=episode,budget=1/relabelled"

The dataset's ("next", "reward") must already hold a reward: the relabelled copy that
srl-reward writes (reward=gt for CRR-GT, any learned method otherwise). `srl-train` does
the same with checkpoints, logging and resume (docs/training.md); this is the loop it
runs, spelled out.
"""

import argparse

import torch
from torchrl.objectives import SoftUpdate

from srl.data import TrajectoryDataset
from srl.envs import make_env
from srl.evaluation import evaluate
from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import ActorPolicy, CRRConfig, CRRLoss

parser = argparse.ArgumentParser()
parser.add_argument("--dataset", required=True)
parser.add_argument("--steps", type=int, default=20_000)
parser.add_argument("--batch", type=int, default=256)
parser.add_argument("--lr", type=float, default=3e-4)
parser.add_argument("--weight", default="binary", choices=["exp", "binary", "bc"])
parser.add_argument("--beta", type=float, default=1.0)
parser.add_argument("--gamma", type=float, default=0.99)
parser.add_argument("--tau", type=float, default=0.005)
parser.add_argument("--eval-episodes", type=int, default=20)
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()
torch.manual_seed(args.seed)
torch.set_num_threads(1)

# 1. Data: uniform transitions (s, a, r, s', done) from the dataset on disk.
data = TrajectoryDataset(args.dataset, batch_size=args.batch)
env = make_env(data.manifest.task, obs="features", seed=1000)
low, high = env.action_spec.space.low, env.action_spec.space.high

# 2. Networks: standardised [features, proprio] -> tanh-Gaussian actor and Q critic.
rows = data.storage.get(torch.randint(len(data), (50_000,)))
x = torch.cat([rows["features"], rows["proprio"]], -1)  # (50000, 55)
encoder = make_encoder("features", features_dim=rows["features"].shape[-1],
                       proprio_dim=rows["proprio"].shape[-1], embed_dim=None)  # fmt: skip
encoder.module.set_normalization(x.mean(0), x.std(0))  # before the loss copies targets
dim = encoder.module.out_dim
actor = make_actor(dim, low, high, hidden_dims=(256, 256))
critic = make_critic(dim, low.numel(), hidden_dims=(256, 256))

# 3. The loss: L_pi = -E[f(A) log pi(a|s)], L_Q = E[(Q(s,a) - r - g(1-d) Q'(s',a'~pi'))^2].
loss = CRRLoss(actor, critic, encoder_network=encoder,
               config=CRRConfig(weight=args.weight, beta=args.beta))  # fmt: skip
loss.make_value_estimator(gamma=args.gamma)
target_update = SoftUpdate(loss, tau=args.tau)
optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

# 4. Train: sample, both losses, one Adam step, Polyak-average the targets.
for step in range(1, args.steps + 1):
    batch = data.sample()
    out = loss(batch)
    optim.zero_grad()
    (out["loss_actor"] + out["loss_qvalue"]).backward()
    optim.step()
    target_update.step()
    if step % 1000 == 0 or step == args.steps:
        print(f"step {step}: loss_actor {out['loss_actor']:.3f} loss_qvalue "
              f"{out['loss_qvalue']:.3f} Q {out['qvalue_mean']:.2f} f {out['weight_mean']:.2f}")  # fmt: skip

# 5. Evaluate the actor's mode in the env: success rate and return.
result = evaluate(ActorPolicy(loss), env, args.eval_episodes)
print(f"success rate {result.success_rate:.2f}, return {result.return_mean:.2f}")
