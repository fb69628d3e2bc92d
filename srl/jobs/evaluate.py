"""The evaluate job: a finished ``srl-train`` run's weights on more episodes than it trained with.

:func:`evaluate_run` rebuilds the agent from the run's own command line (its
``.hydra/overrides.yaml``, composed again with srl's configs, so the nets, inputs and
normalisation match), loads ``final.pt`` (or other weights), rolls the deterministic policy
out in the task's env and writes ``eval_<weights>_<episodes>ep_seed<seed>.json`` into the run.
"""

from __future__ import annotations

import json
import logging
import pickle
import tempfile
from collections.abc import Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from srl.config import compose, validate
from srl.evaluation import evaluate
from srl.jobs.train import RUN_CONFIG, build, make_policy_env
from srl.trainers import Agent

__all__ = ["evaluate_run", "evaluation_path", "load_agent", "load_weights", "run_config"]

log = logging.getLogger(__name__)


def run_config(run_dir: str | Path, overrides: Sequence[str] = ()) -> DictConfig:
    """The config a training run used: its ``config.yaml`` (written by every
    :func:`~srl.jobs.train.run_train`, the pipeline's and :func:`srl.jobs.train`'s
    included), or for runs older than that file, its ``.hydra/overrides.yaml`` composed
    again with today's configs.

    ``overrides`` are applied after the run's own: ``key=value`` dot-list overrides of
    plain keys (e.g. ``device=cpu`` for a run trained on a GPU) on a saved config, any
    Hydra override on a composed one. The run's ``resume`` is dropped.

    Raises:
        FileNotFoundError: ``run_dir`` has neither file (it is not a training run).
    """
    saved = Path(run_dir) / RUN_CONFIG
    if saved.is_file():
        cfg = OmegaConf.load(saved)  # every node build() reads, validated there
        cfg.resume = False
        return OmegaConf.merge(cfg, OmegaConf.from_dotlist(list(overrides)))
    path = Path(run_dir) / ".hydra" / "overrides.yaml"
    if not path.is_file():
        raise FileNotFoundError(
            f"{run_dir} has no {RUN_CONFIG} and no .hydra/overrides.yaml: it is not the "
            "directory of a training run (srl-train, srl-pipeline's train stage, srl.jobs.train)."
        )
    own = [o for o in OmegaConf.load(path) if not str(o).startswith(("hydra.", "resume="))]
    return compose([*own, *overrides])


def load_weights(agent: Agent, weights_path: str | Path, run_dir: str | Path = "") -> Agent:
    """Loads a run's ``weights_path`` (``final.pt``, ``checkpoints/eval_step_<N>.pt``: a
    loss state dict, read weights-only) into ``agent``, built from the run's config.

    Raises:
        FileNotFoundError: no weights file.
        ValueError: not a state dict (a trainer checkpoint), or weights that do not fit.
    """
    weights_path = Path(weights_path)
    if not weights_path.is_file():
        raise FileNotFoundError(f"{weights_path}: no such weights file.")
    try:
        state = torch.load(weights_path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:  # the trainer's checkpoint holds more than tensors
        state = None
    if not isinstance(state, dict) or "trainer" in state:
        raise ValueError(
            f"{weights_path} is not a loss state dict (a trainer checkpoint?); give final.pt "
            "or checkpoints/eval_step_<N>.pt."
        )
    try:
        agent.loss.load_state_dict(state)
    except (RuntimeError, ValueError) as error:  # torch's key or tensordict's shape mismatch
        raise ValueError(
            f"{weights_path} does not fit the agent that {run_dir or 'the run'}'s config builds "
            f"now (trained with other options, or configs whose defaults changed since):\n{error}"
        ) from None
    return agent


def load_agent(
    run_dir: str | Path, weights: str | Path = "final.pt", overrides: Sequence[str] = ()
) -> tuple[dict, Agent]:
    """A training run's agent, rebuilt from its config (:func:`run_config`) with ``weights``
    (relative to ``run_dir``, or absolute) loaded (:func:`load_weights`); and the config's
    validated schemas.

    Raises:
        FileNotFoundError: no run config or no weights file.
        ValueError: ``weights`` that are not a state dict (a trainer checkpoint), or that do
            not fit the agent the config builds now.
    """
    run_dir, weights = Path(run_dir), Path(weights)
    cfg = run_config(run_dir, overrides)
    weights_path = weights if weights.is_absolute() else run_dir / weights
    if not weights_path.is_file():  # before the build: it takes seconds
        raise FileNotFoundError(f"{weights_path}: no such weights file.")
    schemas = validate(cfg)
    with tempfile.TemporaryDirectory() as scratch:  # the trainer's logs and checkpoints
        _, agent = build(cfg, Path(scratch))
    return schemas, load_weights(agent, weights_path, run_dir)


def evaluation_path(run_dir: str | Path, weights: str | Path, episodes: int, seed: int) -> Path:
    """The file :func:`evaluate_run` writes for these weights, episodes and env seed."""
    return Path(run_dir) / f"eval_{Path(weights).stem}_{episodes}ep_seed{seed}.json"


def _saved_evaluation(run_dir: Path, weights: Path, episodes: int, seed: int) -> dict | None:
    """:func:`evaluate_run`'s file for these arguments where it is newer than the weights
    and says it evaluated them (a file that does not is evaluated again, not trusted)."""
    path = evaluation_path(run_dir, weights, episodes, seed)
    weights_file = weights if weights.is_absolute() else run_dir / weights
    if not path.is_file() or not weights_file.is_file():
        return None
    if path.stat().st_mtime < weights_file.stat().st_mtime:
        return None
    try:
        saved = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(saved, dict):
        return None
    said = (saved.get("weights"), saved.get("episodes"), saved.get("seed"))
    if said != (str(weights), episodes, seed) or len(saved.get("successes", ())) != episodes:
        return None
    log.info("%s: reused (written after %s)", path, weights_file)
    return {**saved, "output": str(path)}


def evaluate_run(
    run_dir: str | Path,
    *,
    episodes: int,
    seed: int | None = None,
    weights: str | Path | None = None,
    overrides: Sequence[str] = (),
    reuse: bool = False,
) -> dict:
    """Evaluates a trained run's deterministic policy on ``episodes`` episodes.

    Args:
        run_dir: an ``srl-train`` run directory.
        episodes: how many episodes (>= 1).
        seed: the env's seed; default the run's ``train.eval_seed``, so the first
            episodes start where the run's own evaluations did.
        weights: the loss module's state dict, relative to ``run_dir`` (or absolute):
            ``final.pt`` (the default), ``checkpoints/eval_step_<N>.pt`` (saved at each
            evaluation) or ``checkpoints/step_<N>.pt``; not ``checkpoints/last.pt``, the
            trainer's state.
        overrides: Hydra overrides applied after the run's own (see :func:`run_config`).
        reuse: return the evaluation already in the file this call would write, where it
            was written after the weights and holds these weights, episodes and seed (the
            pipeline's picks that share a policy; ``studies/retrain_probe.py``), with
            ``seed`` given; not with ``overrides``, which that file does not record.

    Returns:
        What the JSON file holds: ``run_dir``, ``weights``, ``episodes``, ``seed``,
        ``success_rate``, ``return`` (the mean undiscounted return), and per episode
        ``successes`` and ``lengths``; plus ``output``, the file's path.

    Raises:
        FileNotFoundError: no ``.hydra/overrides.yaml`` or no weights file.
        ValueError: ``episodes < 1``; ``weights`` that are not a state dict (a trainer checkpoint); weights that
            do not fit the agent the config builds (the run was trained with other
            options, or with configs whose defaults have changed since); or a config
            value out of range (naming its key).

    Examples::

        result = evaluate_run("runs/srl-train/<run name>", episodes=50, overrides=["device=cpu"])
        result["success_rate"], result["output"]
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}.")
    if reuse and overrides:
        raise ValueError("reuse=True with overrides: the saved evaluation does not record them.")
    run_dir = Path(run_dir)
    weights = Path(weights if weights is not None else "final.pt")
    if reuse and seed is not None:
        done = _saved_evaluation(run_dir, weights, episodes, seed)
        if done is not None:
            return done
    schemas, agent = load_agent(run_dir, weights, overrides)
    seed = schemas["train"].eval_seed if seed is None else seed
    # the env as the run's own evaluations saw it (with the policy's observation transform)
    env = make_policy_env(schemas["task"], schemas["obs"], schemas["agent"], seed=seed)
    try:
        result = evaluate(agent.policy, env, episodes)
    finally:
        env.close()
    output = evaluation_path(run_dir, weights, episodes, seed)
    out = {
        "run_dir": str(run_dir), "weights": str(weights), "episodes": episodes, "seed": seed,
        "success_rate": result.success_rate, "return": result.return_mean,
        "successes": result.successes, "lengths": result.lengths,
    }  # fmt: skip
    output.write_text(json.dumps(out, indent=1))
    log.info("%s: %d/%d solved", output, sum(result.successes), episodes)
    return {**out, "output": str(output)}
