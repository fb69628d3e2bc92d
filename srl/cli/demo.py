"""``srl-demo``: the scripted expert on the composed task, with a PNG strip of both cameras.

srl-demo                          # box, pixels, 10 episodes
srl-demo task=insertion scale=tiny demo.noise=0.2
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from PIL import Image
from tqdm import tqdm

from srl.config import env_kwargs, validate
from srl.envs import PIXEL_KEYS, ExpertPolicy, make_env
from srl.envs.expert_eval import ExpertResult

log = logging.getLogger(__name__)


def camera_strip(frames: dict[str, torch.Tensor], count: int, zoom: int) -> np.ndarray:
    """Picks ``count`` evenly spaced steps; each column is front (top) over hand (bottom).

    ``frames`` maps each pixel key to ``(T, H, W, 3)`` uint8.
    """
    steps = np.linspace(0, len(frames["pixels_front"]) - 1, count).round().astype(int)
    columns = [np.concatenate([frames[key][t].numpy() for key in PIXEL_KEYS]) for t in steps]
    strip = np.concatenate(columns, axis=1)  # (2H, count * W, 3)
    return strip.repeat(zoom, axis=0).repeat(zoom, axis=1)


def run_demo(cfg: DictConfig, out_dir: Path) -> ExpertResult:
    schemas = validate(cfg)
    task, obs = schemas["task"], schemas["obs"]
    env = make_env(task.name, seed=cfg.seed, expert=True, **env_kwargs(task, obs))
    policy = ExpertPolicy(env.action_spec, noise=cfg.demo.noise, seed=cfg.seed)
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


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    result = run_demo(cfg, out_dir)
    (out_dir / "demo.json").write_text(json.dumps(result.as_dict(), indent=2))
    print(
        f"expert on {result.task} (noise {result.noise}): solved {result.solved}/"
        f"{result.episodes} = {result.success_rate:.0%}, mean solve step "
        f"{result.mean_solve_step}"
    )
    print(f"camera strip (front over in-hand) and demo.json: {out_dir}")


if __name__ == "__main__":
    main()
