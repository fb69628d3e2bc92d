"""The composition layer: srl's jobs, each from a composed config to its outputs on disk.

:mod:`~srl.jobs.generate` writes a logged dataset, :mod:`~srl.jobs.reward` annotates it
and learns a reward, :mod:`~srl.jobs.train` trains an offline RL policy and evaluates
it, :mod:`~srl.jobs.evaluate` evaluates a finished run's weights on more episodes
(``srl-eval``), :mod:`~srl.jobs.demo` runs the scripted expert. The console scripts
(``srl-generate``, ``srl-reward``, ``srl-train``, ...) are Hydra mains over these;
:mod:`srl.pipeline` chains them with a cache.

The functions below are the same jobs called from Python with keywords (what the
console scripts take as Hydra overrides), the way d3rlpy's ``fit`` is (named apart from
the modules ``generate`` and ``train``, which they call)::

    from srl import jobs

    manifest = jobs.generate_dataset("lift", obs="features", scale="tiny", root="data")
    reward = jobs.learn_reward("data/lift-features-tiny-seed0", method="tgr", out_dir="runs/r")
    summary = jobs.train_policy(reward.relabelled, task="lift", obs="features", run_dir="runs/t",
                         overrides=["train.steps=500"])

Every keyword is a Hydra override, so anything ``srl-train --help`` lists can be given
through ``overrides``; the config is validated before any compute.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from srl.config import compose
from srl.data.schema import Manifest
from srl.jobs.evaluate import evaluate_run
from srl.jobs.generate import run_generate
from srl.jobs.reward import reward_dir_name, run_reward
from srl.jobs.train import run_train
from srl.rewards import RewardRelabel

__all__ = ["RewardRun", "evaluate_run", "generate_dataset", "learn_reward", "train_policy"]


def _quoted(value: str | Path) -> str:
    """A Hydra override value taken literally (paths hold ``,`` and ``=``)."""
    return "'" + str(value).replace("\\", "\\\\").replace("'", "\\'") + "'"


def _dataset_overrides(dataset: str | Path) -> list[str]:
    """``data.root``/``data.name`` at ``dataset`` and, from its manifest, its ``task``."""
    path = Path(dataset)
    manifest = json.loads((path / "manifest.json").read_text()) if path.is_dir() else {}
    task = manifest.get("task")
    return [f"data.root={_quoted(path.parent)}", f"data.name={_quoted(path.name)}"] + (
        [f"task={task}"] if task else []
    )


def generate_dataset(
    task: str, *, obs: str = "features", scale: str = "tiny", root: str | Path = "data",
    seed: int = 0, overrides: list[str] = (),
) -> Manifest:  # fmt: skip
    """Writes (or resumes, or reuses) the dataset ``<root>/<task>-<obs>-<scale>-seed<seed>``.

    Returns:
        Its :class:`~srl.data.schema.Manifest`.
    """
    cfg = compose(
        [f"task={task}", f"obs={obs}", f"scale={scale}", f"data.root={_quoted(root)}", f"seed={seed}",
         *overrides]
    )  # fmt: skip
    return run_generate(cfg)


@dataclass
class RewardRun:
    """What :func:`learn_reward` made.

    Attributes:
        dir: its folder (``reward_model.pt``, ``metrics.json``, ``annotations.json``).
        metrics: ``metrics.json``'s dict (V's scores under ``"quality"``).
        transform: the learned reward as a :class:`~srl.rewards.RewardRelabel` transform.
        relabelled: the relabelled dataset's folder (``None`` with ``reward.relabel=false``).
    """

    dir: Path
    metrics: dict
    transform: RewardRelabel
    relabelled: Path | None


def learn_reward(
    dataset: str | Path, *, out_dir: str | Path, method: str = "tgr",
    supervision: str = "episode", obs: str = "features", scale: str = "tiny", seed: int = 0,
    overrides: list[str] = (),
) -> RewardRun:  # fmt: skip
    """Annotates ``dataset`` (its task from its manifest), learns ``method``'s reward on it,
    scores it on V and writes the relabelled copy, into ``out_dir``."""
    cfg = compose(
        [*_dataset_overrides(dataset), f"obs={obs}", f"scale={scale}", f"reward={method}",
         f"supervision={supervision}", f"seed={seed}", *overrides]
    )  # fmt: skip
    metrics = run_reward(cfg, Path(out_dir))
    run_dir = Path(out_dir) / reward_dir_name(cfg)
    relabelled = metrics.get("relabelled")
    return RewardRun(
        dir=run_dir, metrics=metrics, transform=RewardRelabel.load(run_dir / "reward_model.pt"),
        relabelled=Path(relabelled) if relabelled else None,
    )  # fmt: skip


def train_policy(
    dataset: str | Path, *, run_dir: str | Path, task: str | None = None, agent: str = "crr_mc",
    obs: str = "features", scale: str = "tiny", seed: int = 0, overrides: list[str] = (),
) -> dict:  # fmt: skip
    """Trains ``agent`` on the relabelled ``dataset`` into ``run_dir`` and evaluates it in
    ``task``'s env (default: the dataset's task); returns ``summary.json``'s dict.

    ``agent`` is a ``conf/agent`` option: ``crr_mc`` (default, the CRR variant that learns
    on this project's data), ``crr`` (Wang et al.'s), ``bc`` or ``d4pg``."""
    task_override = [f"task={task}"] if task else []
    cfg = compose(
        [*_dataset_overrides(dataset), *task_override, f"obs={obs}", f"scale={scale}",
         f"agent={agent}", f"train.dataset={_quoted(dataset)}", f"seed={seed}", *overrides]
    )  # fmt: skip
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_train(cfg, run_dir)
