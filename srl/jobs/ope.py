"""The OPE job: a trained policy's value from logged episodes, by fitted Q evaluation, no rollouts.

:func:`run_fqe` fits :class:`~srl.objectives.FQELoss` of a finished run's policy on logged
transitions whose reward is a ground-truth-free signal and writes the estimate to a JSON
file in the run: what ranks reward models and policies on a task without its robot.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path

import torch
from tensordict.nn import TensorDictSequential
from torchrl.objectives import HardUpdate, SoftUpdate

from srl.config import env_kwargs, validate
from srl.config.pipeline import OPE_SIGNALS, OPE_TARGET_UPDATES
from srl.data import TrajectoryDataset
from srl.data.annotate import AnnotationError, Annotations
from srl.envs import make_env
from srl.jobs.evaluate import load_agent, run_config
from srl.jobs.train import batch_history, policy_transform, stored_keys
from srl.nets import FeatureEncoder, make_critic, make_encoder
from srl.objectives import FQELoss
from srl.trainers import Agent

__all__ = ["FIT_SETS", "HELD_OUT", "find_annotations", "ope_path", "run_fqe"]

log = logging.getLogger(__name__)

#: The annotations' episode set each signal's FQE is fitted on: D (every episode reward
#: learning saw, V included) for the learned reward, V alone for V's labels.
FIT_SETS = {"learned": "reward", "validation": "validation"}
#: The set the estimate's start states come from, for both signals: D' minus D, which
#: neither reward learning nor either fit sees.
HELD_OUT = "policy_only"


def ope_path(run_dir: str | Path, signal: str) -> Path:
    """The file :func:`run_fqe` writes by default for ``signal``: ``<run_dir>/ope_<signal>.json``."""
    return Path(run_dir) / f"ope_{signal}.json"


def find_annotations(run_dir: str | Path) -> Path | None:
    """The annotations of a pipeline train stage's run, ``<method>/annotate/annotations.json``
    beside ``<method>/train``; ``None`` for another layout."""
    path = Path(run_dir).resolve().parent / "annotate" / "annotations.json"
    return path if path.is_file() else None


def _check_settings(signal, steps, batch, lr, target_update, tau, hard_interval) -> None:
    if signal not in OPE_SIGNALS:
        raise ValueError(
            f"signal={signal!r} is not allowed; choose one of: {', '.join(OPE_SIGNALS)} "
            "(the ground truth is not an OPE signal)."
        )
    if target_update not in OPE_TARGET_UPDATES:
        raise ValueError(
            f"target_update={target_update!r} is not allowed; choose one of: "
            f"{', '.join(OPE_TARGET_UPDATES)}."
        )
    for key, value in (("steps", steps), ("batch", batch), ("hard_interval", hard_interval)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{key} must be an integer >= 1, got {value!r}.")
    if not lr > 0:
        raise ValueError(f"lr must be > 0, got {lr!r}.")
    if not 0 < tau <= 1:
        raise ValueError(f"tau must be in (0, 1], got {tau!r}.")


def _annotations(annotations: Annotations | str | Path) -> Annotations:
    """``annotations`` loaded with the logged dataset its file names (``"dataset"``)."""
    if isinstance(annotations, Annotations):
        return annotations
    path = Path(annotations)
    if not path.is_file():
        raise FileNotFoundError(
            f"annotations={path}: no such file; give the annotations.json of the reward run "
            "or pipeline job the policy came from (<method>/annotate/annotations.json)."
        )
    try:
        dataset = json.loads(path.read_text())["dataset"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise AnnotationError(
            f"{path}: not an annotations file of srl ({type(error).__name__}: {error}); "
            "annotate again (srl-reward or the pipeline's annotate stage)."
        ) from None
    if not Path(dataset, "manifest.json").is_file():
        raise FileNotFoundError(
            f"{path} annotates the dataset {dataset}, which is not there (a relative path is "
            "read from the current folder); run from where it was annotated."
        )
    return Annotations.load(path, dataset)


def _same_episodes(dataset: TrajectoryDataset, logged: TrajectoryDataset) -> None:
    """Refuses a dataset whose episodes are not the annotated dataset's (a relabelled copy is)."""
    mine, theirs = dataset.episodes, logged.episodes
    same = dataset.num_episodes == logged.num_episodes and all(
        torch.equal(mine.get(k), theirs.get(k)) for k in ("start", "length")
    )
    if not same:
        raise ValueError(
            f"dataset={dataset.root} does not hold the episodes of {logged.root}, which the "
            "annotations split: give that dataset or its relabelled copy (the pipeline's "
            "<method>/relabel/dataset)."
        )


def _check_reward(dataset: TrajectoryDataset) -> None:
    keys = dataset.manifest.keys["steps"]
    if "next.reward" not in keys or not bool(dataset.storage[:].get(("next", "reward")).any()):
        raise ValueError(
            f"dataset={dataset.root}: no reward written (('next', 'reward') is missing or all "
            "zeros): signal=learned reads the learned reward of a relabelled copy; pass the "
            "dataset the policy trained on (srl-reward's relabelled/ folder, the pipeline's "
            "<method>/relabel/dataset), or use signal=validation."
        )


def _policy_encoder(agent: Agent) -> tuple[tuple[int, ...], torch.Tensor, torch.Tensor]:
    """The policy's :class:`~srl.nets.FeatureEncoder`: its input sizes and standardisation
    ``(in_dims, loc, scale)``, read with the loss's parameters (the shared encoder of CRR and
    D4PG, the first module of BC's actor)."""
    loss = agent.loss
    for name in ("encoder_network", "actor_network"):
        net = getattr(loss, name, None)
        found = [m for m in net.modules() if isinstance(m, FeatureEncoder)] if net else []
        if found:
            with getattr(loss, f"{name}_params").to_module(net):
                return found[0].in_dims, found[0].loc.clone(), found[0].scale.clone()
    raise ValueError("the policy has no feature encoder: FQE here reads features only.")


def _make_critic(agent: Agent, *, action_dim: int, hidden_dims: Sequence[int]):
    """FQE's Q network: srl's feature encoder with the policy's standardisation (it has no
    parameters) and a fresh scalar critic head (:func:`~srl.nets.make_critic`)."""
    (features_dim, proprio_dim, *extra), loc, scale = _policy_encoder(agent)
    encoder = make_encoder(
        "features", features_dim=features_dim, proprio_dim=proprio_dim, embed_dim=None,
        hand_frame_dim=extra[0] if extra else 0,
    )  # fmt: skip
    encoder.module.set_normalization(loc, scale)
    head = make_critic(encoder.module.out_dim, action_dim, hidden_dims=tuple(hidden_dims))
    return TensorDictSequential(encoder, head)


def _saved(out: Path, settings: dict, weights: Path) -> dict | None:
    """The result in ``out`` if it was made with ``settings`` from the current ``weights``."""
    if not out.is_file() or out.stat().st_mtime < weights.stat().st_mtime:
        return None
    try:
        saved = json.loads(out.read_text())
    except (OSError, ValueError):
        return None
    return saved if saved.get("settings") == settings else None


def run_fqe(
    run_dir: str | Path,
    *,
    annotations: Annotations | str | Path | None = None,
    signal: str = "learned",
    dataset: str | Path | None = None,
    steps: int = 5000,
    batch: int = 256,
    lr: float = 3e-4,
    target_update: str = "soft",
    tau: float = 0.005,
    hard_interval: int = 100,
    hidden_dims: Sequence[int] | None = None,
    seed: int = 0,
    weights: str | Path = "final.pt",
    out: str | Path | None = None,
    overrides: Sequence[str] = (),
) -> dict:
    r"""Fitted Q evaluation of a trained run's policy on logged episodes, without the env.

    FQE (:class:`~srl.objectives.FQELoss`, Le et al. 2019) fits
    :math:`(1-\gamma)\,Q^\pi` of the run's evaluation policy :math:`\pi` (the deterministic
    actor, or CRR's CWP, as ``srl-eval`` acts) on logged transitions with the run's
    ``gamma``; the estimate is the *normalised value*

    .. math::

        \hat v(\pi) = \frac{1}{|H|} \sum_{e \in H} (1-\gamma)\, Q\bigl(s_0^e, \pi(s_0^e)\bigr)
        \in [0, 1],

    the mean over the start states :math:`s_0^e` of the held-out episodes :math:`H`.

    Which episodes (ids of ``annotations``):

    * fit, ``signal="learned"``: D (``reward``: every episode reward learning saw, V
      included), with the reward of ``dataset`` (the learned reward the policy trained on);
    * fit, ``signal="validation"``: V alone, with the annotators' per-step labels of V
      (:attr:`~srl.data.annotate.Annotations.validation_labels`), the only labels a user
      has besides D_E;
    * held out, both signals: ``policy_only``, D' minus D, which neither reward learning nor
      the fit saw; their start states share the env's start distribution with the fit's.

    The ground truth is never read: only the annotation simulator's labels of V are.

    Args:
        run_dir: a training run (``srl-train``, the pipeline's ``<method>/train``).

    Keyword Args:
        annotations: the annotations the run's reward came from (an ``annotations.json``,
            opened with the logged dataset it names, or :class:`~srl.data.annotate.Annotations`);
            default :func:`find_annotations` (a pipeline run's).
        signal: ``"learned"`` or ``"validation"`` (:data:`~srl.config.pipeline.OPE_SIGNALS`).
        dataset: the transitions' dataset, with the episodes of the annotations' dataset.
            Default: for ``learned`` the run's ``train.dataset`` (relabelled), for
            ``validation`` the annotations' dataset.
        steps: FQE's Adam updates (>= 1).
        batch: transitions per update (>= 1).
        lr: Adam's learning rate (> 0).
        target_update: ``"soft"``, TorchRL's ``SoftUpdate`` of the target critic at rate
            ``tau``, or ``"hard"``, its ``HardUpdate`` every ``hard_interval`` updates.
        tau: the soft update's rate, in (0, 1].
        hard_interval: updates between hard copies (>= 1).
        hidden_dims: the critic's widths; default the agent's (``agent.model.hidden_dims``).
        seed: the critic's initialisation, the batches and a stochastic policy's draws.
        weights: the policy's weights, relative to ``run_dir`` (``final.pt``).
        out: the JSON file; default :func:`ope_path`. One made with the same settings
            from the current weights is returned as it is, not fitted again.
        overrides: applied to the run's config (e.g. ``device=cpu``), as ``srl-eval``'s.

    Returns:
        What the file holds: ``fqe`` (:math:`\hat v`), ``value`` (:math:`\hat v / (1-\gamma)`,
        discounted return units), ``signal``, ``gamma``, ``held_out`` (``set``, ``episodes``,
        per-episode ``estimates``), ``fit`` (``set``, ``episodes``, ``transitions``,
        ``reward_mean``, ``loss``), ``settings``; plus ``output``, the file's path.

    Raises:
        FileNotFoundError: no run config or weights in ``run_dir``, no annotations file
            (or the dataset it names).
        ValueError: an unknown ``signal``, ``steps < 1`` or another setting out of range; a
            policy that reads no features (pixels, embeddings); a dataset with no reward
            written (``learned``) or other episodes than the annotations'; no held-out
            episode. :class:`~srl.data.annotate.AnnotationError`: an unreadable annotations file.

    Examples::

        result = run_fqe("job/tgr_i/train", signal="validation", steps=20000)
        result["fqe"], result["held_out"]["episodes"]
    """
    _check_settings(signal, steps, batch, lr, target_update, tau, hard_interval)
    run_dir = Path(run_dir)
    cfg = run_config(run_dir, overrides)  # FileNotFoundError: not a training run
    weights_path = Path(weights) if Path(weights).is_absolute() else run_dir / weights
    if not weights_path.is_file():
        raise FileNotFoundError(f"{weights_path}: no such weights file.")
    schemas = validate(cfg)
    obs, task, agent_cfg = schemas["obs"], schemas["task"], schemas["agent"]
    if obs.policy != "features":
        raise ValueError(
            f"{run_dir}: obs.policy={obs.policy}: FQE here reads feature observations (a pixel "
            "critic per policy costs a training run); evaluate a policy trained with "
            "obs.policy=features, or roll this one out (srl-eval)."
        )
    if annotations is None:
        annotations = find_annotations(run_dir)
        if annotations is None:
            raise FileNotFoundError(
                f"{run_dir}: no annotations found beside it (../annotate/annotations.json); "
                "pass annotations= (the annotations.json the run's reward was learned from)."
            )
    annotations_path = None if isinstance(annotations, Annotations) else str(annotations)
    notes = _annotations(annotations)
    held_out = notes.policy_only
    if not len(held_out):
        raise ValueError(
            f"annotations {annotations_path or ''}: no policy_only episode (D is all of D', "
            "supervision.reward_fraction=1): no start state is held out of reward learning; "
            "annotate with supervision.reward_fraction < 1."
        )
    fit_ids = getattr(notes, FIT_SETS[signal])
    if dataset is None:
        dataset = schemas["train"].dataset if signal == "learned" else notes.dataset.root
    data = TrajectoryDataset(dataset, check_values=False, verify=schemas["data"].verify)
    _same_episodes(data, notes.dataset)
    if signal == "learned":
        _check_reward(data)
    gamma = float(schemas["root"].gamma)
    if not gamma < 1:
        raise ValueError(
            f"{run_dir}: gamma={gamma}: FQE estimates the normalised value (1 - gamma) Q, "
            "which needs gamma < 1 (pass overrides=['gamma=0.99'] to evaluate at another)."
        )
    hidden = list(hidden_dims) if hidden_dims is not None else list(agent_cfg.model.hidden_dims)
    settings = {
        "signal": signal, "dataset": str(Path(dataset).resolve()),
        "dataset_hash": data.manifest.content_hash,
        "annotations_hash": notes.dataset.manifest.content_hash,
        "annotation_seed": notes.seed, "fqe_seed": seed, "steps": steps, "batch": batch,
        "lr": lr, "target_update": target_update, "tau": tau, "hard_interval": hard_interval,
        "hidden_dims": hidden, "gamma": gamma, "weights": str(weights),
    }  # fmt: skip
    out = Path(out) if out is not None else ope_path(run_dir, signal)
    saved = _saved(out, settings, weights_path)
    if saved is not None:
        log.info("%s: FQE with these settings is done, reused", out)
        return {**saved, "output": str(out)}

    torch.manual_seed(seed)
    _, agent = load_agent(run_dir, weights, overrides)
    probe = make_env(task.name, seed=0, **env_kwargs(task, obs))
    num_props, action_dim = probe.num_props, probe.action_spec.shape[-1]
    probe.close()
    transform = policy_transform(agent_cfg, "features", num_props)
    torch.manual_seed(seed)
    critic = _make_critic(agent, action_dim=action_dim, hidden_dims=hidden)
    loss = FQELoss(agent.policy, critic, reward_scale=1 - gamma)
    loss.make_value_estimator(gamma=gamma)
    written = {k: tuple(transform.in_keys) for k in transform.out_keys} if transform else {}
    data.storage.sample_only(stored_keys(loss.in_keys, written))
    history = batch_history(data, agent_cfg, obs, transform)  # obs.policy_frames > 1

    rows = data.episode_rows(fit_ids)  # (N,)
    labels = notes.validation_labels if signal == "validation" else None  # (N,), rows' order

    def transitions(index: torch.Tensor):
        td = data.storage.get(rows[index])
        if transform is not None:
            td = transform(td)
        if history is not None:
            td.set("index", rows[index])
            td = history(td)
        if labels is not None:
            td.set(("next", "reward"), labels[index].unsqueeze(-1).to(torch.float32))
        return td

    reward_mean = float(
        labels.mean()
        if labels is not None
        else data.storage[:].get(("next", "reward"))[rows].mean()
    )
    loss.train()
    optim = torch.optim.Adam(loss.parameters(), lr=lr)
    updater = (
        SoftUpdate(loss, tau=tau)
        if target_update == "soft"
        else HardUpdate(loss, value_network_update_interval=hard_interval)
    )
    generator = torch.Generator().manual_seed(seed)
    recent: list[float] = []
    log.info(
        "FQE of %s on %d %s transitions (%s episodes), %d steps", run_dir, len(rows), signal,
        FIT_SETS[signal], steps,
    )  # fmt: skip
    for step in range(steps):
        index = torch.randint(len(rows), (batch,), generator=generator)
        out_td = loss(transitions(index))
        optim.zero_grad()
        out_td["loss_qvalue"].backward()
        optim.step()
        updater.step()
        recent = (recent + [out_td["loss_qvalue"].item()])[-100:]
        if (step + 1) % max(1, steps // 10) == 0:
            log.info("FQE step %d/%d: loss %.4g", step + 1, steps, sum(recent) / len(recent))
    loss.eval()

    starts = data.episodes.get("start")[held_out].reshape(-1)  # (E,) rows of s_0
    s0 = data.storage.get(starts)
    if transform is not None:
        s0 = transform(s0)
    estimates = loss.value(s0)  # (E,)
    if not bool(torch.isfinite(estimates).all()):
        raise ValueError(
            f"{run_dir}: FQE diverged (non-finite estimates); lower lr or use more steps with "
            "target_update=hard."
        )
    fqe = float(estimates.mean())
    result = {
        "run_dir": str(run_dir), "signal": signal, "gamma": gamma,
        "fqe": fqe, "value": fqe / (1 - gamma),
        "held_out": {"set": HELD_OUT, "episodes": [int(i) for i in held_out.tolist()],
                     "estimates": [float(v) for v in estimates.tolist()]},
        "fit": {"set": FIT_SETS[signal], "episodes": len(fit_ids), "transitions": len(rows),
                "reward_mean": reward_mean, "loss": sum(recent) / len(recent)},
        "annotations": annotations_path, "settings": settings,
    }  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(out)
    log.info("%s: FQE estimate %.4f (normalised) over %d held-out starts", out, fqe, len(starts))
    return {**result, "output": str(out)}
