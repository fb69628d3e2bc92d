"""Where a box BC policy goes wrong: per-episode failure classes beside a shadow expert.

    python studies/box_diagnose.py runs/bc_probe/final-box-s0.pt --episodes 20
    python studies/box_diagnose.py expert --episodes 20   # the expert itself, same classes

Rolls the policy out on ``make_env("box", obs="features", seed=1000, expert=True)`` (the
probe's evaluation episodes); the expert runs in the env as a shadow, planning from the
states the policy reaches. Each episode gets one class: ``solved``, ``never_grasps``
(brick never 3 cm above its start), ``drops`` (lifted, then back on the table outside
the box), ``misplaces`` (ends in or on the box but not solved), ``stalls`` (the
hand moved < 1 cm over the last 60 steps, brick never lifted), and flags for hand-wall
contact. ``--expert-until carry`` lets the expert grasp and lift, then the policy
carries and places (the two stages' success apart). At the first close (fingers 0.25 rad above their pre-shape) it records the grip
point's offset from the brick in the brick's frame, the hand's yaw relative to the
expert's planned grasp yaw, and the shadow expert's plan. ``--frames DIR`` saves PNGs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch
from bc_probe import inputs, make_net  # studies/ is on sys.path when run as a script

from srl.envs import make_env
from srl.envs.control import yaw_of


def load_policy(path: str, props: int):
    blob = torch.load(path, weights_only=True)  # tensors and plain args only: no code runs
    args = SimpleNamespace(**blob["args"])
    mean, std, low, high = blob["norm"]
    net = make_net(mean.numel(), low.numel(), args)
    net.load_state_dict(blob["net"])

    @torch.no_grad()
    def act(td):
        x = (inputs(td, props, args.hand_frame) - mean) / std
        return (low + (net(x) + 1) / 2 * (high - low)).numpy()

    return act


def wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def episode(env, act, frames: Path | None, k: int, expert_until: str | None = None) -> dict:
    task, physics, expert = env.task, env.physics, env.expert
    td = env.reset()
    box_ids = set(physics.bind(task.box.mjcf_model.find_all("geom")).element_id.tolist())
    robot_ids = task._robot_geom_ids
    plan0 = expert.plan
    z0 = task.brick_centre(physics)[2]
    start_xy = task.brick_centre(physics)[:2].copy()
    was_closing = False
    rec = {
        "plan0": [plan0.axis, plan0.sign, round(plan0.yaw, 2), plan0.offset, plan0.shift],
        "plan0_open_q": plan0.open_q,
        "wall_contacts": 0,
        "max_lift": 0.0,
        "closes": [],
        "replans": 0,
    }
    grip_hist, lifted_at, phase_hist = [], None, []
    last_plan = plan0
    for t in range(400):
        if expert_until is not None and expert.phase == expert_until:
            expert_until = None  # hand over to the policy from here on
        if act is None or expert_until is not None:
            td["action"] = td["expert_action"]
        else:
            td["action"] = torch.as_tensor(act(td), dtype=torch.float32)
        td_action = td["action"].numpy()
        if frames is not None and t % 10 == 0:
            img = np.concatenate([td["pixels_front"].numpy(), td["pixels_hand"].numpy()], 1)
            _save(img, frames / f"ep{k:02d}-t{t:03d}.png")
        td = env.step(td)["next"]
        brick = task.brick_centre(physics)
        tcp, rot = expert.ctl.tcp()
        grip = physics.data.site_xpos[expert.ctl.grip_id].copy()
        grip_hist.append(grip)
        phase_hist.append(expert.phase)
        if expert.plan is not last_plan:
            rec["replans"] += 1
            last_plan = expert.plan
        lift = brick[2] - z0
        rec["max_lift"] = max(rec["max_lift"], float(lift))
        if lift > 0.03 and lifted_at is None:
            lifted_at = t
        for g1, g2 in zip(physics.data.contact.geom1, physics.data.contact.geom2, strict=True):
            if (g1 in box_ids and g2 in robot_ids) or (g2 in box_ids and g1 in robot_ids):
                rec["wall_contacts"] += 1
                break
        closing = float(np.mean(td_action[6:])) > 2.5
        if closing and not was_closing:
            centre, brot = expert._prop_frame(physics)
            rel = brot.T @ (np.r_[grip[:2], tcp[2]] - centre)
            target, target_rot = expert._pose(physics, expert.plan)
            rec["closes"].append(
                {
                    "t": t,
                    "grip_in_brick": [round(float(v), 4) for v in rel],
                    "hand_vs_plan_yaw_deg": round(
                        np.rad2deg(wrap(yaw_of(rot[:, 0]) - yaw_of(target_rot[:, 0]))), 1
                    ),
                    "hand_vs_brick_axis_mod_pi_deg": round(
                        np.rad2deg(
                            (yaw_of(rot[:, 0]) - yaw_of(brot[:2, expert.plan.axis]) + np.pi / 2)
                            % np.pi
                            - np.pi / 2
                        ),
                        1,
                    ),
                    "shadow_phase": expert.phase,
                    "plan": [
                        expert.plan.axis,
                        expert.plan.sign,
                        expert.plan.offset,
                        expert.plan.shift,
                    ],
                    "brick_moved": round(float(np.linalg.norm(centre[:2] - start_xy)), 3),
                }
            )
        was_closing = closing
        if td["done"].item():
            break
    solved = bool(td["solved"].item())
    pos, brot = task.box_frame(physics)
    p = brot.T @ (task.brick_centre(physics) - pos)
    in_box = bool(np.all(np.abs(p[:2]) < task.box.outer_half + 0.01))
    moved = np.linalg.norm(grip_hist[-1] - grip_hist[max(0, len(grip_hist) - 60)])
    if solved:
        kind = "solved"
    elif rec["max_lift"] < 0.03:
        kind = "stalls" if moved < 0.01 and not rec["closes"] else "never_grasps"
    elif in_box:
        kind = "misplaces"
    else:
        kind = "drops"
    rec.update(
        kind=kind,
        steps=t + 1,
        lifted_at=lifted_at,
        final_in_box_frame=[round(float(v), 3) for v in p],
        last_moved=round(float(moved), 3),
        shadow_phases=sorted(set(phase_hist)),
    )
    return rec


def _save(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.kron(img, np.ones((3, 3, 1), dtype=img.dtype))).save(path)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="a bc_probe .pt, or 'expert'")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--frames", default=None)
    p.add_argument("--out", default=None)
    p.add_argument(
        "--expert-until",
        default=None,
        help="the expert acts until its phase first becomes this (e.g. carry), the policy after",
    )
    p.add_argument("--only", type=int, nargs="*", default=None, help="episode indices to run")
    args = p.parse_args()
    torch.set_num_threads(1)
    obs = "both" if args.frames else "features"
    env = make_env("box", obs=obs, seed=args.seed, expert=True)
    act = None if args.policy == "expert" else load_policy(args.policy, env.num_props)
    rows = []
    for k in range(args.episodes):
        if args.only and k not in args.only:
            env.reset()
            continue
        frames = Path(args.frames) if args.frames else None
        rows.append(episode(env, act, frames, k, args.expert_until))
        r = rows[-1]
        print(
            k,
            r["kind"],
            "plan0",
            r["plan0"],
            "closes",
            r["closes"],
            "lift",
            round(r["max_lift"], 3),
            "walls",
            r["wall_contacts"],
            "final",
            r["final_in_box_frame"],
            flush=True,
        )
    kinds = {}
    for r in rows:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    print(json.dumps(kinds))
    if args.out:
        Path(args.out).write_text(json.dumps({"kinds": kinds, "episodes": rows}, indent=1))


if __name__ == "__main__":
    main()
