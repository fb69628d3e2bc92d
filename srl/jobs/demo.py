"""The demo job: the scripted expert on a composed task, with a PNG strip of both cameras."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from PIL import Image
from tqdm import tqdm

from srl.config import env_kwargs, validate
from srl.envs import PIXEL_KEYS, ExpertPolicy, make_env
from srl.envs.expert_eval import ExpertResult

__all__ = ["camera_strip", "run_demo"]


def camera_strip(frames: dict[str, torch.Tensor], count: int, zoom: int) -> np.ndarray:
    """Picks ``count`` evenly spaced steps; each column is front (top) over hand (bottom).

    ``frames`` maps each pixel key to ``(T, H, W, 3)`` uint8.
    """
    steps = np.linspace(0, len(frames["pixels_front"]) - 1, count).round().astype(int)
    columns = [np.concatenate([frames[key][t].numpy() for key in PIXEL_KEYS]) for t in steps]
    strip = np.concatenate(columns, axis=1)  # (2H, count * W, 3)
    return strip.repeat(zoom, axis=0).repeat(zoom, axis=1)


def run_demo(cfg: DictConfig, out_dir: Path) -> ExpertResult:
    """The scripted expert on ``cfg``'s task for ``demo.episodes`` episodes; the first
    episode's cameras go to ``out_dir/cameras.png`` (pixel obs only)."""
    schemas = validate(cfg)
    task, obs, seed = schemas["task"], schemas["obs"], schemas["root"].seed
    env = make_env(task.name, seed=seed, expert=True, **env_kwargs(task, obs))
    policy = ExpertPolicy(env.action_spec, noise=cfg.demo.noise, seed=seed)
    solve_steps, steps = [], 0
    bar = tqdm(range(cfg.demo.episodes), desc=f"expert on {task.name}", unit="episode")
    with torch.no_grad():
        for episode in bar:
            td = env.rollout(task.max_steps, policy)
            steps += td.shape[0]
            solve_steps.append(env.tracker.solved_at)
            if episode == 0 and env.use_pixels:
                frames = {key: td["next", key] for key in PIXEL_KEYS}
                strip = camera_strip(frames, cfg.demo.frames, cfg.demo.zoom)
                Image.fromarray(strip).save(out_dir / "cameras.png")
            solved = sum(s is not None for s in solve_steps)
            bar.set_postfix(success=f"{solved}/{episode + 1}")
    env.close()
    solved = [s for s in solve_steps if s is not None]
    return ExpertResult(
        task=task.name, episodes=len(solve_steps), noise=cfg.demo.noise, solved=len(solved),
        success_rate=len(solved) / len(solve_steps),
        mean_solve_step=float(np.mean(solved)) if solved else None,
        steps_per_second=float("nan"), solve_steps=solve_steps,
    )  # fmt: skip
