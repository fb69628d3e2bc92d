"""srl's main job from Python: generate a dataset, learn a reward, train a policy on it.

    python examples/python_api.py                       # lift, features, tiny: ~1 min here
    python examples/python_api.py --scale quick --method tgr_i --steps 5000

The same three jobs as `srl-generate`, `srl-reward` and `srl-train` (srl.jobs), called
with keywords; anything else those commands take goes in `overrides` as a Hydra override.
Generation starts worker processes, which import this file again: hence the main guard.
"""

import argparse
import json

from srl import jobs


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="lift")
    parser.add_argument("--scale", default="tiny")
    parser.add_argument("--method", default="tgr", help="gt | sqil | oril | tgr | tgr_i | ...")
    parser.add_argument(
        "--agent", default="crr_mc", help="crr_mc | crr (Wang et al.'s) | bc | d4pg"
    )
    parser.add_argument("--steps", type=int, default=200, help="policy updates")
    parser.add_argument("--root", default="data", help="where datasets live")
    parser.add_argument("--out", default="runs/python_api", help="where the runs go")
    args = parser.parse_args()

    # 1. A logged dataset of mixed quality (reused if it is already there).
    manifest = jobs.generate_dataset(args.task, obs="features", scale=args.scale, root=args.root)
    dataset = f"{args.root}/{args.task}-features-{args.scale}-seed0"
    print(
        f"dataset: {dataset}, {manifest.episodes} episodes, {manifest.success_fraction:.0%} solved"
    )

    # 2. Simulated annotators, a learned reward scored on V, and the relabelled copy. On a
    #    tiny dataset every success goes into D_E, so that there is something to learn from.
    tiny = ["supervision.probability=1.0", "supervision.validation_fraction=0.2", "reward.t0=3"]
    reward = jobs.learn_reward(
        dataset, method=args.method, scale=args.scale, out_dir=f"{args.out}/reward",
        overrides=tiny if args.scale == "tiny" else [],
    )  # fmt: skip
    print(f"{args.method}: V AUC-PR {reward.metrics['quality']['auc_pr']:.3f} ({reward.dir})")

    # 3. Offline RL on the relabelled dataset, evaluated in the env.
    summary = jobs.train_policy(
        reward.relabelled, agent=args.agent, scale=args.scale, run_dir=f"{args.out}/train",
        overrides=[f"train.steps={args.steps}", "train.progress=false"],
    )  # fmt: skip
    print(json.dumps({k: summary[k] for k in ("steps", "final_success_rate")}))


if __name__ == "__main__":
    main()
