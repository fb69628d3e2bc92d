"""Learn a time-guided reward (TGR, paper eq. 3-4) from a few demonstrations, score it on V.

One page, every tensor operation in sight; ``srl-reward reward=tgr`` does the same with
checkpoints, early stopping and the other six methods.

    srl-generate task=lift obs=features scale=cpu     # data/lift-features-cpu-seed0
    python examples/train_reward.py --dataset data/lift-features-cpu-seed0 --steps 2000
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F

from srl.data import TrajectoryDataset, annotate
from srl.metrics import reward_quality
from srl.rewards import NetReward, RewardRelabel, tgr_labels

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--dataset", default="data/lift-features-cpu-seed0")
p.add_argument("--t0", type=int, default=150, help="rows t >= t0 of a demonstration are positive")
p.add_argument("--steps", type=int, default=2000)
p.add_argument("--batch-size", type=int, default=256)
p.add_argument("--lr", type=float, default=3e-4)
p.add_argument("--eval-every", type=int, default=250)
p.add_argument("--seed", type=int, default=0)
p.add_argument("--budget", type=int, default=1, help="1, 2, 4 or 8 times the paper's 1/16")
p.add_argument("--probability", type=float, default=None, help="override the draw probability")
p.add_argument("--reward-fraction", type=float, default=0.5)
p.add_argument("--validation-fraction", type=float, default=0.025)
p.add_argument("--out", default="reward_model.pt")
args = p.parse_args()
torch.manual_seed(args.seed)
torch.set_num_threads(1)

# 1. The simulated annotators: D_E (successful episodes), V (per-step labels), D_U.
dataset = TrajectoryDataset(args.dataset)
ann = annotate(dataset, supervision="episode", seed=args.seed, budget=args.budget,
               probability=args.probability, reward_fraction=args.reward_fraction,
               validation_fraction=args.validation_fraction)  # fmt: skip
print(ann.summary())

# 2. Eq. 3: demonstration rows 0 up to t0, 1 after; unlabelled rows 0.
t, length = ann.step_index(ann.demos)
demo_labels = tgr_labels(t, length, args.t0, "step")  # (demo rows,)
demo_rows, unl_rows = ann.rows(ann.demos), ann.rows(ann.unlabelled)
early, late = demo_rows[demo_labels == 0], demo_rows[demo_labels == 1]
val_rows = ann.rows(ann.validation)
hints = {
    "D_E's rows before t0": "--t0 above 0", "D_E's rows from t0": "--t0 below the demos' lengths",
    "D_U": "--reward-fraction or --probability below 1, or a dataset with failed episodes",
    "V": "--validation-fraction above 0",
}  # fmt: skip
pools = {"D_E's rows before t0": early, "D_E's rows from t0": late, "D_U": unl_rows, "V": val_rows}
empty = [name for name, rows in pools.items() if len(rows) == 0]
if empty:  # each loss term (and V's score) needs rows: say which is empty, not torch.randint
    raise SystemExit(
        f"train_reward.py: {' and '.join(empty)} empty in {args.dataset}; try "
        + "; ".join(hints[name] for name in empty)
        + "."
    )


def next_obs(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The next observation of each row: R scores the state a transition leads to."""
    td = dataset.storage.get(rows)
    return td["next", "features"], td["next", "proprio"]


# Preload every next observation we will need (feature datasets fit in RAM).
inputs = {name: next_obs(rows) for name, rows in
          {"early": early, "late": late, "unl": unl_rows, "val": val_rows}.items()}  # fmt: skip
features_dim = inputs["unl"][0].shape[-1]

# 3. The reward net: standardised features and proprio into an MLP, one logit.
model = NetReward("features", features_dim=features_dim)
all_f = torch.cat([inputs[k][0] for k in ("early", "late", "unl")])
all_p = torch.cat([inputs[k][1] for k in ("early", "late", "unl")])
model.head.set_normalization(
    {"features": (all_f.mean(0), all_f.std(0)), "proprio": (all_p.mean(0), all_p.std(0))}
)
optimizer = torch.optim.Adam(model.parameters(), lr=args.lr)


def sample(name: str, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    f, q = inputs[name]
    idx = torch.randint(len(f), (n,))
    return f[idx], q[idx]


best, best_state = -1.0, None
for step in range(1, args.steps + 1):
    # Eq. 4 is a sum of three expectations: a third of the batch from each term.
    n = args.batch_size // 3
    terms = {"early": 0.0, "late": 1.0, "unl": 0.0}
    loss = 0.0
    for name, target in terms.items():
        f, q = sample(name, n)
        logits = model.logits(f, q).reshape(-1)  # (n,)
        loss = loss + F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, target))
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()

    if step % args.eval_every == 0 or step == args.steps:
        model.eval()
        with torch.no_grad():
            scores = torch.sigmoid(model.logits(*inputs["val"])).reshape(-1)  # R on V
        model.train()
        q = reward_quality(scores, ann.validation_labels)
        if q.auc_pr > best:
            best, best_state = q.auc_pr, {k: v.clone() for k, v in model.state_dict().items()}
        print(f"step {step:5d}  loss {loss.item():.4f}  V: AUC-PR {q.auc_pr:.3f} "
              f"precision {q.precision:.3f} F1 {q.f_score:.3f}")  # fmt: skip

# 4. Keep the state that scored best on V; save it as a relabelling transform.
model.load_state_dict(best_state)
RewardRelabel(model.eval()).save(args.out)
print(f"best V AUC-PR {best:.3f}; saved {args.out} (RewardRelabel.load reads it)")
