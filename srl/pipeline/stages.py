"""The stages of a pipeline job, one class each with a common shape.

A stage has an output folder, the configuration that decides its output
(:meth:`Stage.config`, hashed with the upstream stage's hash into ``done.json``) and a
:meth:`Stage.run` over the jobs of :mod:`srl.jobs` (generate, reward, train, ope) and
``srl-report``'s builder. ``generate`` and ``report`` act on the whole job; the others on
one method, in ``<job dir>/<method>/``. Data flows one way: each stage reads what its
upstream stage wrote (the reward stage the annotate stage's annotations, the train stage
the relabel stage's dataset), and an agent that reads no reward (BC) skips the reward and
relabel stages and trains on the logged dataset.
"""

from __future__ import annotations

import fcntl
import json
import logging
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from omegaconf import DictConfig, OmegaConf

from srl.config import validate
from srl.data import TrajectoryDataset
from srl.data.annotate import Annotations, unused_keys
from srl.data.generate import generate
from srl.data.schema import Manifest
from srl.jobs.embeddings import encoder_hash
from srl.jobs.generate import generate_config
from srl.jobs.reward import REWARD_FREE_KEYS, reward_dir_name, reward_inputs, run_reward
from srl.jobs.train import run_train, training_device
from srl.pipeline.cache import code_version, config_hash
from srl.rewards import RewardRelabel
from srl.rewards.active import make_annotations
from srl.rewards.relabel import relabel_dataset

log = logging.getLogger(__name__)

#: Options that change how a stage reports progress, never what it writes.
_COSMETIC = {
    "reward": REWARD_FREE_KEYS,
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
    content_hash: str | None = None  # the dataset's, once the generate step has seen it


@dataclass
class MethodRun:
    """One method of a job: its own composed config and folder, and its stages' hashes."""

    method: str
    cfg: DictConfig
    dir: Path
    job: Job
    hashes: dict[str, str] = field(default_factory=dict)
    resume: bool = False  # set by the runner when an interrupted train stage continues
    #: stage -> folder, for the stages another run did (a pick's annotate ... train are its
    #: candidate's); the others are ``dir/<stage>``.
    stage_dirs: dict[str, Path] = field(default_factory=dict)
    #: model selection (``pipeline.select``): the metric that picked this run's reward model
    #: and ``{"candidate", "setting", "candidates", "grid"}``; ``None``: no selection.
    selected_by: str | None = None
    selection: dict | None = None
    #: a pick's method run before selection (what decides its result with the grid)
    base: MethodRun | None = None

    @property
    def label(self) -> str:
        """How the log and errors name this run: the method, and the pick's metric or the
        candidate's folder."""
        return str(self.dir.relative_to(self.job.dir))

    @property
    def agent(self) -> str:
        return str(self.cfg.agent.name)

    @property
    def reads_reward(self) -> bool:
        """Whether this method's agent reads rewards (BC does not: no reward, no relabel)."""
        return validate(self.cfg)["agent"].reads_reward

    def stage_dir(self, stage: str) -> Path:
        return self.stage_dirs.get(stage, self.dir / stage)


class Stage:
    """A stage: ``out_dir``, the ``config`` that matters (hashed), and ``run``."""

    name: ClassVar[str]
    upstream: ClassVar[str | None]  # the stage whose output (and hash) this one reads
    #: its work checkpoints as it goes: an interrupted run of the same key continues in its
    #: folder (the others are emptied and run again).
    resumable: ClassVar[bool] = False

    def applies(self, run) -> bool:
        """Whether ``run`` has this stage at all (BC has no reward and relabel stages)."""
        return True

    def upstream_of(self, run) -> str | None:
        """The stage whose output ``run``'s instance of this stage reads."""
        return self.upstream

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
    """2. The simulated annotators: D, D_E (or D_0), V, D_U and TGR-i's halves; with
    ``supervision=active``, the episodes a reward ensemble chose (``rounds.json``: each
    round's)."""

    name, upstream = "annotate", "generate"

    def config(self, run: MethodRun) -> dict:
        supervision = run.cfg.supervision
        # mixed's and active's options decide nothing for the paper's two kinds (their
        # hashes stay)
        drop = unused_keys(supervision.kind)
        return {"supervision": _container(supervision, drop), "seed": int(run.cfg.seed)}

    @staticmethod
    def annotations(run: MethodRun) -> Path:
        return run.stage_dir("annotate") / "annotations.json"

    def run(self, run: MethodRun) -> dict:
        groups = validate(run.cfg)
        result = make_annotations(
            TrajectoryDataset(run.job.dataset), groups["supervision"], seed=int(run.cfg.seed),
            device=str(training_device(groups["root"].device)),
        )  # fmt: skip
        annotations, out = result.annotations, self.out_dir(run)
        annotations.save(self.annotations(run))
        if result.history:
            (out / "rounds.json").write_text(json.dumps(result.history, indent=1))
        (out / "summary.txt").write_text(annotations.summary() + "\n")
        log.info("%s: %s", run.method, annotations.summary())
        return {"counts": annotations.counts}


class RewardStage(Stage):
    """3. Learn the reward (:func:`srl.jobs.reward.run_reward`) from the annotate stage's
    annotations. Agents that read no reward (BC) have no reward stage. OT on embeddings
    (``reward.ot_input=embedding``) keys on ``obs.encoder``'s weights hash too
    (:func:`srl.jobs.reward.reward_inputs`): another encoder is another reward."""

    name, upstream = "reward", "annotate"
    resumable = True  # every head checkpoints (srl.rewards.training.train_reward)

    def applies(self, run: MethodRun) -> bool:
        return run.reads_reward

    def config(self, run: MethodRun) -> dict:
        groups = validate(run.cfg)
        obs = str(groups["obs"].reward)
        steps, batch = groups["scale"].reward_budget(obs)
        reward = groups["reward"].record()  # an option added since: only off its old value
        reward["threshold"] = None  # the relabel stage's (the model is R's either way)
        return {
            "reward": {k: v for k, v in reward.items() if k not in _COSMETIC["reward"]},
            "obs": obs,
            "steps": steps,
            "batch": batch,
            "device": str(groups["root"].device),
            **reward_inputs(groups),  # OT on embeddings: the encoder's weights hash
        }

    @staticmethod
    def reward_dir(run: MethodRun) -> Path:
        return run.stage_dir("reward") / reward_dir_name(run.cfg)

    #: The reward options that decide no head a method trains, only how many refinement
    #: iterations run and how their last heads make one reward (TGR-i, ORIL-i).
    HEAD_FREE = ("iterations", "combine")

    def heads_key(self, run: MethodRun, upstream: str | None) -> str:
        """The hash of what decides the heads this stage trains: its configuration without
        :attr:`HEAD_FREE`, the annotate stage's hash and the code (``config_hash``). Two
        stages of one key train the same head under the same checkpoint name."""
        config = self.config(run)
        reward = {k: v for k, v in config["reward"].items() if k not in self.HEAD_FREE}
        return config_hash("reward-heads", {**config, "reward": reward}, upstream)

    def checkpoints(self, run: MethodRun) -> Path:
        """Where the reward run's heads checkpoint (:class:`~srl.rewards.training.HeadTrainer`)."""
        return self.reward_dir(run) / "checkpoints"

    def run(self, run: MethodRun) -> dict:
        cfg = run.cfg.copy()
        cfg.reward.relabel = False  # the relabel stage writes the copy
        cfg.reward.threshold = None  # and thresholds it: the model and its V scores are R's
        annotations = Annotations.load(AnnotateStage.annotations(run), run.job.dataset)
        metrics = run_reward(cfg, self.out_dir(run), annotations=annotations)
        log.info("%s: V %s", run.method, json.dumps(metrics["quality"]))
        return {"reward_dir": str(self.reward_dir(run))}


class RelabelStage(Stage):
    """4. A copy of the dataset whose ``("next", "reward")`` is the learned reward's: R, or
    ``[R >= reward.threshold]`` (:attr:`~srl.rewards.config.RewardConfig.relabel_threshold`;
    none for a reward that is {0, 1} already). One reward model relabels under any threshold."""

    name, upstream = "relabel", "reward"

    def applies(self, run: MethodRun) -> bool:
        return run.reads_reward

    @staticmethod
    def threshold(run: MethodRun) -> float | None:
        return validate(run.cfg)["reward"].relabel_threshold

    def config(self, run: MethodRun) -> dict:
        threshold = self.threshold(run)  # only where set: the keys made before it stay
        return {} if threshold is None else {"threshold": threshold}

    @staticmethod
    def dataset(run: MethodRun) -> Path:
        return run.stage_dir("relabel") / "dataset"

    def run(self, run: MethodRun) -> dict:
        transform = RewardRelabel.load(
            RewardStage.reward_dir(run) / "reward_model.pt", threshold=self.threshold(run)
        )
        relabelled = relabel_dataset(
            transform, run.job.dataset, self.dataset(run), note=reward_dir_name(run.cfg)
        )
        return {"dataset": str(relabelled.root)}


def policy_inputs(cfg: DictConfig) -> dict:
    """What the policy reads beside the dataset and the options, as the train stage's key
    holds it: for an ``obs.policy=embedding`` policy, the weights hash of ``obs.encoder``
    (the hash its cache is filed under), so that another encoder trains another policy;
    ``obs.policy_frames`` where it is not 1; ``{}`` for a one-frame features or pixel
    policy, whose keys stay as they were."""
    inputs = {}
    if str(cfg.obs.policy) == "embedding":
        inputs["encoder_hash"] = encoder_hash(cfg.obs.encoder)
    if cfg.obs.get("policy_frames", 1) != 1:  # only off its default: the keys made before
        inputs["policy_frames"] = int(cfg.obs.policy_frames)
    return inputs


class TrainStage(Stage):
    """5. Offline RL (:func:`srl.jobs.train.run_train`): CRR or D4PG on the relabelled
    dataset, or BC on D_E of the logged one. The trainer evaluates the policy in the env
    every ``train.eval_every`` updates and at the end; an interrupted stage resumes."""

    name, upstream = "train", "relabel"
    resumable = True

    def upstream_of(self, run: MethodRun) -> str:
        return "relabel" if run.reads_reward else "annotate"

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
            **policy_inputs(cfg),  # an embedding policy: its encoder's weights hash
        }

    def run(self, run: MethodRun) -> dict:
        cfg = run.cfg.copy()
        cfg.train.dataset = str(RelabelStage.dataset(run) if run.reads_reward else run.job.dataset)
        if run.method == "bc":  # BC clones D_E (D_0), the demonstrations of the annotators
            cfg.train.episodes = str(AnnotateStage.annotations(run))
        cfg.resume = run.resume
        summary = run_train(cfg, self.out_dir(run))
        return {"steps": summary["steps"], "final_success_rate": summary.get("final_success_rate")}


class OPEStage(Stage):
    """5b. Off-policy evaluation, only with ``pipeline.ope.enabled``: fitted Q evaluation of
    the final policy (:func:`srl.jobs.ope.run_fqe`) on logged transitions rewarded by
    ``pipeline.ope.signal`` (the relabel stage's learned reward, or V's labels), estimated
    at the start states of the annotations' ``policy_only`` episodes, into ``ope/ope.json``.
    BC has no learned reward: with ``signal=learned`` it has no ope stage."""

    name, upstream = "ope", "train"

    def applies(self, run: MethodRun) -> bool:
        settings = validate(run.cfg)["pipeline"].ope
        return settings.enabled and (settings.signal == "validation" or run.reads_reward)

    def config(self, run: MethodRun) -> dict:
        return validate(run.cfg)["pipeline"].ope.settings()

    @staticmethod
    def result(run: MethodRun) -> Path:
        return run.stage_dir("ope") / "ope.json"

    @staticmethod
    def check(cfg: DictConfig) -> None:
        """Refuses, before any compute, an enabled ope stage whose policy reads no features."""
        groups = validate(cfg)
        if groups["pipeline"].ope.enabled and groups["obs"].policy != "features":
            raise ValueError(
                f"pipeline.ope.enabled=true, but obs.policy={groups['obs'].policy}: FQE reads "
                "feature observations only; use obs.policy=features or pipeline.ope.enabled=false."
            )

    def run(self, run: MethodRun) -> dict:
        from srl.jobs.ope import run_fqe

        settings = validate(run.cfg)["pipeline"].ope
        annotations = Annotations.load(AnnotateStage.annotations(run), run.job.dataset)
        learned = settings.signal == "learned"
        result = run_fqe(
            run.stage_dir("train"), annotations=annotations, signal=settings.signal,
            dataset=RelabelStage.dataset(run) if learned else run.job.dataset,
            steps=settings.steps, batch=settings.batch, lr=settings.lr,
            target_update=settings.target_update, tau=settings.tau,
            hard_interval=settings.hard_interval, hidden_dims=settings.hidden_dims,
            seed=int(run.cfg.seed), out=self.result(run),
        )  # fmt: skip
        log.info("%s: FQE (%s) %.4f", run.label, settings.signal, result["fqe"])
        return {"fqe": result["fqe"], "signal": settings.signal}


def _ope_entry(run: MethodRun) -> dict | None:
    """``result.json``'s ``ope``: the ope stage's estimate, or ``None`` where it has none."""
    if not OPEStage().applies(run):
        return None
    saved = json.loads(OPEStage.result(run).read_text())
    return {
        "fqe": saved["fqe"], "value": saved["value"], "signal": saved["signal"],
        "held_out": saved["held_out"]["set"], "held_out_episodes": len(saved["held_out"]["episodes"]),
        "fit": saved["fit"]["set"], "fit_transitions": saved["fit"]["transitions"],
        "steps": saved["settings"]["steps"],
    }  # fmt: skip


class EvaluateStage(Stage):
    """6. The method's scores into ``<method>/result.json`` (schema 1, what ``srl-report``
    reads): the policy's evaluations in the env and the reward's quality on V (and, with
    ``pipeline.ope.enabled``, the ope stage's estimate). With
    ``pipeline.report_episodes`` > 0 it first evaluates the final weights on that many
    episodes of ``pipeline.report_seed`` (:func:`srl.jobs.evaluate.evaluate_run`, into the
    train stage's folder), and that is the method's ``final`` figure."""

    name, upstream = "evaluate", "train"

    def upstream_of(self, run: MethodRun) -> str:
        return "ope" if OPEStage().applies(run) else "train"

    def config(self, run: MethodRun) -> dict:
        settings = validate(run.cfg)["pipeline"]
        if not settings.report_episodes:
            return {}
        return {"report_episodes": settings.report_episodes, "report_seed": settings.report_seed}

    def run(self, run: MethodRun) -> dict:
        from srl.jobs.evaluate import evaluate_run

        settings = validate(run.cfg)["pipeline"]
        report = None
        if settings.report_episodes:
            train_dir = run.stage_dir("train")
            episodes, seed = settings.report_episodes, settings.report_seed
            # under selection another metric may have picked the same candidate: its
            # policy is evaluated already
            reuse = run.selection is not None
            report = evaluate_run(train_dir, episodes=episodes, seed=seed, reuse=reuse)
        result = method_result(run, report, ope=_ope_entry(run))
        (run.dir / "result.json").write_text(json.dumps(result, indent=1))
        return {"final": result["final"]}


def method_result(run: MethodRun, report: dict | None = None, *, ope: dict | None = None) -> dict:
    """``result.json`` of one method (schema 1; see docs/pipeline.md): ``final`` is
    ``report``'s figure (:func:`srl.jobs.evaluate.evaluate_run`'s dict) when given, else the
    last training evaluation's; ``ope`` (the ope stage's estimate) is added when given."""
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
    learned = run.method not in ("gt", "bc")
    reward_dir = RewardStage.reward_dir(run) if run.reads_reward else None
    quality = iterations = None
    if learned and reward_dir is not None:
        metrics = json.loads((reward_dir / "metrics.json").read_text())
        quality = {k: float(metrics["quality"][k]) for k in QUALITY_KEYS}
        iterations = metrics.get("iterations")  # TGR-i's own report (None for the others)
    final = evaluations[-1] if report is None else report
    return {
        "schema": 1,
        "task": str(cfg.task.name),
        "obs_reward": str(cfg.obs.reward),
        "obs_policy": str(cfg.obs.policy),
        "method": run.method,
        "agent": run.agent,
        # active: the chooser and the episodes shown (SupervisionConfig.result_tag)
        **validate(cfg)["supervision"].result_fields(),
        "seed": int(cfg.seed),
        "scale": str(cfg.scale.name),
        "reward_quality": quality,
        # the relabelling's [R >= threshold] (None: R itself)
        "threshold": RelabelStage.threshold(run) if run.reads_reward else None,
        "reward_iterations": iterations,
        "evaluations": evaluations,
        "final": {k: float(final[k]) for k in ("success_rate", "return")},
        "selected_by": run.selected_by,
        "selection": run.selection,
        "report": None
        if report is None
        else {k: report[k] for k in ("episodes", "seed", "weights", "successes")},
        "train_dir": str(train_dir.resolve()),
        "reward_dir": str(reward_dir.resolve()) if reward_dir is not None else None,
        "code": code_version(),  # srl's version, git revision and source hash that ran it
    } | ({"ope": ope} if ope is not None else {})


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
    AnnotateStage(), RewardStage(), RelabelStage(), TrainStage(), OPEStage(), EvaluateStage(),
)  # fmt: skip
