"""The stages of a pipeline job, one class each with a common shape.

A stage has an output folder, the configuration that decides its output
(:meth:`Stage.config`, hashed with the upstream stage's hash into ``done.json``) and a
:meth:`Stage.run` that reuses the building blocks of ``srl-generate``, ``srl-reward``,
``srl-train`` and ``srl-report``. ``generate`` and ``report`` act on the whole job; the
others on one method, in ``<job dir>/<method>/``.
"""

from __future__ import annotations

import fcntl
import json
import logging
import re
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from omegaconf import DictConfig, OmegaConf

from srl.cli.generate import generate_config
from srl.cli.reward import run_dir_name, run_reward
from srl.cli.train import run_train
from srl.config import validate
from srl.data import TrajectoryDataset, annotate
from srl.data.generate import generate
from srl.data.schema import Manifest
from srl.rewards import RewardRelabel
from srl.rewards.relabel import relabel_dataset

log = logging.getLogger(__name__)

#: Options that change how a stage reports progress, never what it writes.
_COSMETIC = {
    "reward": ("progress", "threads", "relabel"),
    "train": ("dataset", "episodes", "progress", "threads", "logger", "log_every", "compile"),
}
#: Reward-quality keys of result.json (``srl.report.results.QUALITY_METRICS``).
QUALITY_KEYS = ("auc_pr", "precision", "recall", "f_score", "roc_auc")


def _container(node, drop=()) -> dict:
    data = OmegaConf.to_container(node, resolve=True)
    return {k: v for k, v in data.items() if k not in drop}


@dataclass
class Job:
    """One Hydra job: its config, folder, and what the method configs are composed from."""

    cfg: DictConfig
    dir: Path
    dataset: Path
    hashes: dict[str, str] = field(default_factory=dict)


@dataclass
class MethodRun:
    """One method of a job: its own composed config and folder, and its stages' hashes."""

    method: str
    cfg: DictConfig
    dir: Path
    job: Job
    hashes: dict[str, str] = field(default_factory=dict)
    resume: bool = False  # set by the runner when an interrupted train stage continues

    @property
    def agent(self) -> str:
        return str(self.cfg.agent.name)

    def stage_dir(self, stage: str) -> Path:
        return self.dir / stage


class Stage:
    """A stage: ``out_dir``, the ``config`` that matters (hashed), and ``run``."""

    name: ClassVar[str]
    upstream: ClassVar[str | None]  # the stage whose output (and hash) this one reads

    def out_dir(self, run) -> Path:
        return run.stage_dir(self.name)

    def config(self, run) -> dict:
        raise NotImplementedError

    def run(self, run) -> dict:
        """Does the work into :meth:`out_dir`; returns extra fields for ``done.json``."""
        raise NotImplementedError


@contextmanager
def _locked(path: Path):
    """An exclusive lock file: parallel jobs of a sweep generate one dataset once."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class GenerateStage(Stage):
    """1. The logged dataset at ``data.root/data.name``: reused when its manifest holds the
    same generator configuration, resumed when partial, generated otherwise."""

    name, upstream = "generate", None

    def run(self, job: Job) -> dict:
        """Returns the dataset's ``content_hash``, and ``cached``: whether it was there."""
        with _locked(job.dataset.parent / f".{job.dataset.name}.lock"):
            cached = self.existing_hash(job) is not None
            manifest = generate(generate_config(job.cfg), job.dataset)
        return {"content_hash": manifest.content_hash, "cached": cached}

    @staticmethod
    def existing_hash(job: Job) -> str | None:
        """The hash of whatever finished dataset ``job.dataset`` holds (``None``: none)."""
        if not (job.dataset / "manifest.json").exists():
            return None
        manifest = Manifest.read(job.dataset)
        return manifest.content_hash


class AnnotateStage(Stage):
    """2. The simulated annotators: D, D_E (or D_0), V, D_U and TGR-i's halves."""

    name, upstream = "annotate", "generate"

    def config(self, run: MethodRun) -> dict:
        return {"supervision": _container(run.cfg.supervision), "seed": int(run.cfg.seed)}

    def run(self, run: MethodRun) -> dict:
        supervision = validate(run.cfg)["supervision"]
        annotations = annotate(
            TrajectoryDataset(run.job.dataset), seed=int(run.cfg.seed), **supervision.kwargs()
        )
        out = self.out_dir(run)
        annotations.save(out / "annotations.json")
        (out / "summary.txt").write_text(annotations.summary() + "\n")
        log.info("%s: %s", run.method, annotations.summary())
        return {"counts": annotations.counts}


class RewardStage(Stage):
    """3. Learn the reward (``srl-reward``'s :func:`~srl.cli.reward.run_reward`); BC's
    stage memorises D_E (sqil) only so that the trainer gets a relabelled dataset."""

    name, upstream = "reward", "annotate"

    def config(self, run: MethodRun) -> dict:
        steps, batch = validate(run.cfg)["scale"].reward_budget(str(run.cfg.obs.reward))
        return {
            "reward": _container(run.cfg.reward, _COSMETIC["reward"]),
            "obs": str(run.cfg.obs.reward),
            "steps": steps,
            "batch": batch,
            "device": str(run.cfg.device),
        }

    @staticmethod
    def reward_dir(run: MethodRun) -> Path:
        return run.stage_dir("reward") / run_dir_name(run.cfg)

    def run(self, run: MethodRun) -> dict:
        cfg = run.cfg.copy()
        cfg.reward.relabel = False  # the relabel stage writes the copy
        metrics = run_reward(cfg, self.out_dir(run))
        log.info("%s: V %s", run.method, json.dumps(metrics["quality"]))
        return {"reward_dir": str(self.reward_dir(run))}


class RelabelStage(Stage):
    """4. A copy of the dataset whose ``("next", "reward")`` is the learned reward's."""

    name, upstream = "relabel", "reward"

    def config(self, run: MethodRun) -> dict:
        return {}

    @staticmethod
    def dataset(run: MethodRun) -> Path:
        return run.stage_dir("relabel") / "dataset"

    def run(self, run: MethodRun) -> dict:
        transform = RewardRelabel.load(RewardStage.reward_dir(run) / "reward_model.pt")
        relabelled = relabel_dataset(
            transform, run.job.dataset, self.dataset(run), note=run_dir_name(run.cfg)
        )
        return {"dataset": str(relabelled.root)}


class TrainStage(Stage):
    """5. Offline RL (``srl-train``'s :func:`~srl.cli.train.run_train`): CRR or D4PG on the
    relabelled dataset, or BC on D_E. The trainer evaluates the policy in the env every
    ``train.eval_every`` updates and at the end; an interrupted stage resumes."""

    name, upstream = "train", "relabel"

    def config(self, run: MethodRun) -> dict:
        cfg = run.cfg
        return {
            "agent": _container(cfg.agent),
            "train": _container(cfg.train, _COSMETIC["train"]),
            "obs": {k: cfg.obs[k] for k in ("env", "policy", "image_size")},
            "task": _container(cfg.task),
            "gamma": float(cfg.gamma),
            "seed": int(cfg.seed),
            "on_demos": run.method == "bc",
        }

    def run(self, run: MethodRun) -> dict:
        cfg = run.cfg.copy()
        cfg.train.dataset = str(RelabelStage.dataset(run))
        if run.method == "bc":  # BC clones D_E (D_0), the demonstrations of the annotators
            cfg.train.episodes = str(run.stage_dir("annotate") / "annotations.json")
        cfg.resume = run.resume
        summary = run_train(cfg, self.out_dir(run))
        return {"steps": summary["steps"], "final_success_rate": summary.get("final_success_rate")}


class EvaluateStage(Stage):
    """6. The method's scores into ``<method>/result.json`` (schema 1, what ``srl-report``
    reads): the policy's evaluations in the env and the reward's quality on V."""

    name, upstream = "evaluate", "train"

    def config(self, run: MethodRun) -> dict:
        return {}

    def run(self, run: MethodRun) -> dict:
        result = method_result(run)
        (run.dir / "result.json").write_text(json.dumps(result, indent=1))
        return {"final": result["final"]}


def reward_iterations(models: list[dict], combined: list[dict] | None = None) -> list[dict] | None:
    """TGR-i's V scores per refinement iteration; ``None`` for other methods.

    Each row holds the scores of the model iteration ``i`` gives, ``(R^A_i + R^B_i) / 2``,
    from srl-reward's ``metrics.json`` ``iterations`` (``combined``), and under
    ``"heads"`` each head's own scores at its selected (best) checkpoint. Metrics written
    before ``iterations`` existed fall back to the mean of the two heads' scores.
    ``combine=distill``'s last model (``tgr_i-distilled``) is no iteration's head: its
    scores are ``reward_quality``."""
    by_iteration: dict[int, dict[str, dict]] = {}
    for model in models:
        match = re.fullmatch(r"tgr_i-([AB])(\d+)", model["name"])
        if match is None or "history" not in model:
            continue
        half, iteration = match[1], int(match[2])
        best = next((h for h in model["history"] if h["step"] == model["best_step"]), None)
        if best is not None and all(k in best for k in QUALITY_KEYS):
            by_iteration.setdefault(iteration, {})[half] = {k: best[k] for k in QUALITY_KEYS}
    if not by_iteration:
        return None
    combined = {int(row["iteration"]): row for row in combined or []}
    rows = []
    for iteration in sorted(by_iteration):
        heads = by_iteration[iteration]
        if iteration in combined:
            scores = {k: float(combined[iteration][k]) for k in QUALITY_KEYS}
        else:
            scores = {k: sum(h[k] for h in heads.values()) / len(heads) for k in QUALITY_KEYS}
        rows.append({"iteration": iteration, **scores, "heads": heads})
    return rows


def method_result(run: MethodRun) -> dict:
    """``result.json`` of one method (schema 1; see docs/pipeline.md)."""
    cfg = run.cfg
    train_dir = run.stage_dir("train")
    summary = json.loads((train_dir / "summary.json").read_text())
    evaluations = [
        {
            "step": int(e["step"]),
            "success_rate": float(e["success_rate"]),
            "return": float(e["return"]),
        }
        for e in summary["evaluations"]
    ]
    if not evaluations:
        raise ValueError(f"{train_dir}/summary.json holds no evaluation: nothing to score.")
    reward_dir = RewardStage.reward_dir(run)
    metrics = json.loads((reward_dir / "metrics.json").read_text())
    learned = run.method not in ("gt", "bc")
    quality = {k: float(metrics["quality"][k]) for k in QUALITY_KEYS} if learned else None
    return {
        "schema": 1,
        "task": str(cfg.task.name),
        "obs_reward": str(cfg.obs.reward),
        "obs_policy": str(cfg.obs.policy),
        "method": run.method,
        "agent": run.agent,
        "supervision": str(cfg.supervision.kind),
        "budget": int(cfg.supervision.budget),
        "seed": int(cfg.seed),
        "scale": str(cfg.scale.name),
        "reward_quality": quality,
        "reward_iterations": (
            reward_iterations(metrics["models"], metrics.get("iterations")) if learned else None
        ),
        "evaluations": evaluations,
        "final": {k: evaluations[-1][k] for k in ("success_rate", "return")},
        "train_dir": str(train_dir.resolve()),
        "reward_dir": str(reward_dir.resolve()) if run.method != "bc" else None,
    }


class ReportStage(Stage):
    """7. ``srl-report`` over the job folder: ``report/report.md``, ``report.csv`` and the
    figures (curves of every method). Always re-run: it only reads the result files."""

    name, upstream = "report", None

    def out_dir(self, job: Job) -> Path:
        return job.dir / "report"

    def run(self, job: Job) -> dict:
        """Returns :func:`srl.report.build_report`'s dict (invalid result files are listed
        as skipped, not fatal: a failed method must not hide the others)."""
        from srl.report import build_report

        out = self.out_dir(job)
        out.mkdir(parents=True, exist_ok=True)
        return build_report(job.dir, out, skip_invalid=True)


METHOD_STAGES: tuple[Stage, ...] = (
    AnnotateStage(), RewardStage(), RelabelStage(), TrainStage(), EvaluateStage(),
)  # fmt: skip
