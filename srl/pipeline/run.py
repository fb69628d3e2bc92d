"""Runs a job's stages in order, skipping those whose ``done.json`` matches.

:func:`run_pipeline` is what ``srl-pipeline`` calls with the composed config: the
dataset once for the job, then annotate, reward, relabel, train and evaluate for each
method into ``<job dir>/<method>/``, then the report over the job folder.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing
import shutil
import time
import traceback
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from srl.config import CONF_DIR, TIMESTEP_METHODS, job_methods, validate
from srl.config.pipeline import STEP_LABELLED, SelectConfig, folder_name
from srl.jobs.generate import dataset_folder_problem, dataset_path
from srl.metrics import select_best
from srl.pipeline.cache import config_hash, is_done, mark_done, mark_started, read_marker
from srl.pipeline.records import (
    check_dataset,
    read_record,
    save_method_failure,
    save_method_records,
)
from srl.pipeline.share import SharedOutputs
from srl.pipeline.stages import (
    METHOD_STAGES,
    GenerateStage,
    Job,
    MethodRun,
    OPEStage,
    ReportStage,
    RewardStage,
    Stage,
)
from srl.report.results import CANDIDATES_DIR
from srl.rewards.sweep import read_quality

log = logging.getLogger(__name__)

_GROUP_KEYS = ("reward", "agent", "supervision")


class PipelineError(RuntimeError):
    """A stage that cannot run (its input is missing or stale), or methods that failed.

    Attributes:
        result: what :func:`run_pipeline` would have returned (``None`` if nothing ran).
    """

    def __init__(self, message: str, result: dict | None = None):
        super().__init__(message)
        self.result = result


def _override_key(override: str) -> str:
    return override.lstrip("+~").split("=", 1)[0].split("@", 1)[0]


def method_overrides(cfg: DictConfig, overrides: list[str], method: str) -> list[str] | None:
    """The overrides that compose ``method``'s config from the job's (``None``: the job's
    config is already the method's)."""
    reward = None if method == "bc" else method  # BC learns no reward: the job's group stays
    agent = "bc" if method == "bc" else None
    # D_0's step labels: timestep or mixed supervision has them, the other kinds (episode,
    # active, whose labels are episode-level) have not
    timestep = method in TIMESTEP_METHODS and cfg.supervision.kind not in STEP_LABELLED
    same_reward = reward is None or cfg.reward.method == reward
    same_agent = agent is None or cfg.agent.name == agent
    if same_reward and same_agent and not timestep:
        return None
    changed = (
        ({"reward"} if reward else set())
        | ({"agent"} if agent else set())
        | ({"supervision"} if timestep else set())
    )
    kept = [o for o in overrides if _override_key(o) not in changed]
    new = [f"reward={reward}"] if reward else []
    if agent:
        new.append(f"agent={agent}")
    if timestep:  # sup_demo and sup_and_flat learn from D_0's step labels
        new.append("supervision=timestep")
    return kept + new


def compose_method(cfg, overrides, method, *, config_name: str) -> DictConfig:
    """``method``'s config: the job's overrides, with its reward (and agent, supervision)."""
    edited = method_overrides(cfg, overrides, method)
    if edited is None:
        return cfg
    if GlobalHydra.instance().is_initialized():
        return compose(config_name, overrides=edited)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name, overrides=edited)


def _clear(path: Path, job_dir: Path) -> None:
    """Empties a stage's folder before it runs again (only ever inside the job folder)."""
    if path.exists():
        if job_dir.resolve() not in path.resolve().parents:
            raise PipelineError(f"refusing to delete {path}: it is outside the job folder.")
        shutil.rmtree(path)


class _Runner:
    def __init__(
        self, job: Job, selected: list[str], force: list[str], share: SharedOutputs | None = None
    ):
        self.job, self.selected, self.force, self.share = job, selected, force, share
        self.skipped: list[str] = []
        self.ran: list[str] = []
        self.shared: list[str] = []

    def stage(self, stage: Stage, run, label: str) -> None:
        if not stage.applies(run):
            return
        source = stage.upstream_of(run)
        upstream = run.hashes.get(source) if source else None
        if source and upstream is None:
            if stage.name in self.selected:
                raise PipelineError(
                    f"{label}: stage {stage.name} needs stage {source}'s output, which "
                    f"has not been made with this configuration; run it first "
                    f"(add {source} to pipeline.stages)."
                )
            return
        digest = config_hash(stage.name, stage.config(run), upstream)
        out = stage.out_dir(run)
        done = is_done(out, digest)
        if stage.name not in self.selected:
            if done:
                run.hashes[stage.name] = digest
            return
        if done and stage.name not in self.force:
            log.info("%s: %s is done (%s), skipped", label, stage.name, out)
            self.skipped.append(f"{label}:{stage.name}")
            run.hashes[stage.name] = digest
            if self.share is not None:
                self.share.add(stage.name, digest, out)
            return
        source = None
        if self.share is not None and stage.name not in self.force:
            source = self.share.find(stage.name, digest, out)
        if source is not None:  # another job folder made this output: copied, not computed
            _clear(out, self.job.dir)
            seconds = self.share.copy(stage.name, source, out)
            mark_done(out, stage.name, digest, seconds, shared_from=str(source))
            log.info("%s: %s shared from %s -> %s", label, stage.name, source, out)
            self.shared.append(f"{label}:{stage.name}")
            run.hashes[stage.name] = digest
            return
        started = read_marker(out, "started.json")
        # An interrupted stage of this configuration that checkpoints continues; any other
        # is emptied first (a stage whose key changed, or one that cannot resume).
        resume = stage.resumable and not done and bool(started) and started.get("hash") == digest
        run.resume = resume and stage.name == "train" and (out / "checkpoints/last.pt").exists()
        if not resume:
            _clear(out, self.job.dir)
        mark_started(out, stage.name, digest)
        log.info("%s: %s%s -> %s", label, stage.name, " (resumed)" if resume else "", out)
        heads = self._seed_heads(stage, run, upstream, out, label)
        start = time.perf_counter()
        extra = stage.run(run)
        if heads is not None:
            extra["heads_key"] = heads
        mark_done(out, stage.name, digest, time.perf_counter() - start, **extra)
        if heads is not None:
            self.share.add_heads(heads, out, stage.checkpoints(run))
        run.resume = False
        run.hashes[stage.name] = digest
        self.ran.append(f"{label}:{stage.name}")
        if self.share is not None:
            self.share.add(stage.name, digest, out)

    def _seed_heads(self, stage: Stage, run, upstream: str | None, out: Path, label: str):
        """A reward stage about to run with ``pipeline.share``: its heads key, after copying
        in the finished heads another stage of that key trained (``None``: no sharing)."""
        if self.share is None or not isinstance(stage, RewardStage):
            return None
        key = stage.heads_key(run, upstream)
        if stage.name in self.force:  # computed again on purpose: nothing copied in
            return key
        copied = self.share.seed_heads(key, out, stage.checkpoints(run))
        if copied:
            log.info("%s: reward heads shared, resumed from their checkpoints: %s", label,
                     ", ".join(copied))  # fmt: skip
        return key

    def generate(self) -> None:
        job, stage = self.job, GenerateStage()
        if "generate" in self.selected:
            problem = dataset_folder_problem(job.dataset)
            if problem is not None:
                raise PipelineError(problem)
            start = time.perf_counter()
            extra = stage.run(job)  # a finished dataset of another configuration raises
            if extra["cached"]:
                log.info("dataset %s: cached (same generator configuration)", job.dataset)
                self.skipped.append("generate")
            else:
                log.info("dataset %s ready (%.0f s)", job.dataset, time.perf_counter() - start)
                self.ran.append("generate")
            content_hash = extra["content_hash"]
        else:
            content_hash = GenerateStage.existing_hash(job)
            if content_hash is None and self.selected != ["report"]:
                raise PipelineError(
                    f"stage generate is skipped but {job.dataset} holds no finished dataset; "
                    "run it (add generate to pipeline.stages) or point data.root/data.name at one."
                )
        if content_hash is not None:
            job.content_hash = content_hash
            job.hashes["generate"] = config_hash("generate", {"content_hash": content_hash})


def _recorded(records: str | None, targets: list[MethodRun], runner: _Runner) -> dict[str, Path]:
    """The runs whose cell ``records`` holds for their current settings (label -> recorded
    result.json); each one's result is put in its folder, where the job's report reads it,
    unless that folder has its own."""
    if not records:
        return {}
    out = {}
    for run in targets:
        path = read_record(records, run)
        if path is None:
            continue
        out[run.label] = path
        runner.skipped.append(f"{run.label}:recorded")
        log.info("%s: recorded in %s, skipped", run.label, path.parent)
        if not (run.dir / "result.json").exists():
            run.dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, run.dir / "result.json")
    return out


def setting_tag(setting: dict) -> str:
    """A candidate's folder name: ``lr=0.0001,t0=50`` (``as-configured`` for the empty
    setting; a hash when long)."""
    if not setting:
        return "as-configured"
    tag = ",".join(
        f"{key}={json.dumps(value, separators=(',', ':')).strip(chr(34))}"
        for key, value in setting.items()
    )
    return folder_name(tag, "setting-")


def selection_runs(
    base: MethodRun, select: SelectConfig
) -> tuple[list[MethodRun], list[MethodRun]]:
    """``base``'s reward-model candidates (one per setting of the grid it reads, each
    validated) and its picks, one per metric, whose models are chosen by :func:`choose`."""
    candidates = []
    for setting in select.candidates(base.method):
        cfg = base.cfg.copy()
        for key, value in setting.items():
            OmegaConf.update(cfg, f"reward.{key}", value, merge=False)
        try:
            validate(cfg)
        except ValueError as error:
            raise PipelineError(f"{base.method}: candidate {setting}: {error}") from None
        tag = setting_tag(setting)
        candidates.append(
            MethodRun(base.method, cfg, base.dir / CANDIDATES_DIR / tag, base.job,
                      selection={"candidate": tag, "setting": setting})
        )  # fmt: skip
    picks = [
        MethodRun(base.method, base.cfg, base.dir / f"best-{metric}", base.job,
                  selected_by=metric, base=base)
        for metric in select.metrics
    ]  # fmt: skip
    return candidates, picks


def choose(base: MethodRun, candidates: list[MethodRun], picks: list[MethodRun]) -> dict:
    """Gives each pick the candidate whose reward model scored best on V by its metric
    (ties to the first in string order, :func:`srl.metrics.select_best`): its config and
    its stages' folders. Writes ``<method>/selection.json``; returns what it holds."""
    qualities = {
        candidate.selection["candidate"]: read_quality(
            RewardStage.reward_dir(candidate) / "metrics.json"
        )
        for candidate in candidates
    }
    scores = {tag: dataclasses.asdict(quality) for tag, quality in qualities.items()}
    by_tag = {c.selection["candidate"]: c for c in candidates}
    chosen = {}
    for pick in picks:
        tag = select_best(qualities, pick.selected_by)
        winner = by_tag[tag]
        pick.cfg = winner.cfg
        pick.stage_dirs = {
            s: winner.stage_dir(s) for s in ("annotate", "reward", "relabel", "train")
        }
        pick.selection = {
            "candidate": tag, "setting": winner.selection["setting"],
            "candidates": len(candidates), "scores": scores,
        }  # fmt: skip
        chosen[pick.selected_by] = tag
        log.info("%s: best by %s on V: %s", base.method, pick.selected_by, tag)
    summary = {"picks": chosen, "scores": scores}
    base.dir.mkdir(parents=True, exist_ok=True)
    (base.dir / "selection.json").write_text(json.dumps(summary, indent=1))
    return summary


def _plain_start_method() -> None:
    """joblib's loky workers make ``loky`` the default start method, whose Popen cannot
    start the plain ``multiprocessing`` processes of TorchRL's collectors (generation)."""
    if multiprocessing.get_start_method(allow_none=True) == "loky":
        multiprocessing.set_start_method("spawn", force=True)


def run_pipeline(
    cfg: DictConfig,
    job_dir: str | Path,
    *,
    overrides: list[str] = (),
    config_name: str = "pipeline",
) -> dict:
    """Runs the selected stages of the job ``cfg`` into ``job_dir``.

    Args:
        cfg: the composed config (validated here, before any compute).
        job_dir: the job's folder (Hydra's run or sweep-job directory).
        overrides: the overrides ``cfg`` was composed with; each further method's config
            is composed from them with its own ``reward`` (``agent=bc`` for ``bc``,
            ``supervision=timestep`` for sup_demo and sup_and_flat).
        config_name: the primary config those are composed from.

    Returns:
        ``{"methods", "results" (method -> result.json path), "failed" (method -> error),
        "ran", "skipped", "shared" (stage labels; shared: copied from another job folder,
        :mod:`srl.pipeline.share`), "report" (the srl-report dict, or None)}``.

    Raises:
        PipelineError: a selected stage whose input is missing or stale, or failed methods
            (after the others ran and were reported).
    """
    groups = validate(cfg)
    settings = groups["pipeline"]
    if settings.report_episodes and settings.report_seed == groups["train"].eval_seed:
        raise PipelineError(
            f"pipeline.report_seed={settings.report_seed} is train.eval_seed too: the reported "
            "episodes would start where the training evaluations (what a checkpoint choice "
            "sees) did. Give them different seeds."
        )
    if settings.records:
        try:
            Path(settings.records).mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise PipelineError(
                f"pipeline.records={settings.records}: cannot keep records there ({error}); "
                "give a folder this job may write."
            ) from None
    _plain_start_method()
    methods = job_methods(settings.methods, groups["reward"].method, groups["agent"].name)
    log.info("methods: %s", ", ".join(methods))
    job = Job(cfg=cfg, dir=Path(job_dir), dataset=dataset_path(cfg))
    job.dir.mkdir(parents=True, exist_ok=True)
    selected = settings.selected
    share = SharedOutputs(settings.share) if settings.share else None
    runner = _Runner(job, selected, list(settings.force), share)
    # Every method's config (and every selection candidate's) composes and validates
    # before the first stage runs.
    select = settings.select
    units: list[tuple[MethodRun, list[MethodRun], list[MethodRun]]] = []
    for method in methods:
        method_cfg = compose_method(cfg, list(overrides), method, config_name=config_name)
        validate(method_cfg)
        try:
            OPEStage.check(method_cfg)
        except ValueError as error:
            raise PipelineError(f"{method}: {error}") from None
        run = MethodRun(method, method_cfg, job.dir / method, job)
        if select.selects(method):
            units.append((run, *selection_runs(run, select)))
        else:
            units.append((run, [], [run]))
    targets = [target for _, _, unit_targets in units for target in unit_targets]
    recorded = _recorded(settings.records, targets, runner)
    pending = [u for u in units if any(t.label not in recorded for t in u[2])]
    if pending:
        runner.generate()
        if settings.records:
            try:
                check_dataset(settings.records, job)
            except ValueError as error:
                raise PipelineError(str(error)) from None
    failed: dict[str, str] = {}
    for base, candidates, unit_targets in pending:
        (base.dir / "error.txt").unlink(missing_ok=True)  # a past failure: not this run's
        try:
            for run in [*candidates, *unit_targets]:
                run.hashes["generate"] = job.hashes.get("generate")
                if run.hashes["generate"] is None:
                    run.hashes.pop("generate")
            for candidate in candidates:  # its reward model only; the picks train policies
                for stage in METHOD_STAGES[:2]:
                    runner.stage(stage, candidate, candidate.label)
            if candidates and "reward" not in selected:  # e.g. pipeline.stages=[annotate]
                log.info(
                    "%s: no reward stage, so no reward model to pick: picks not run", base.method
                )
                continue
            if candidates:
                choose(base, candidates, unit_targets)
            for run in unit_targets:
                if run.label in recorded:
                    continue
                (run.dir / "error.txt").unlink(missing_ok=True)
                for stage in METHOD_STAGES:
                    runner.stage(stage, run, run.label)
                if settings.records and (run.dir / "result.json").exists():
                    log.info(
                        "%s: records -> %s", run.label, save_method_records(settings.records, run)
                    )
        except PipelineError:
            raise
        except Exception as error:  # one failing method must not lose the others' results
            log.error("%s failed: %s", base.method, error)
            base.dir.mkdir(parents=True, exist_ok=True)
            (base.dir / "error.txt").write_text(traceback.format_exc())
            failed[base.method] = f"{type(error).__name__}: {error}"
            if settings.records:
                try:
                    save_method_failure(settings.records, base, traceback.format_exc())
                except OSError as record_error:  # the failure is in the log and error.txt
                    log.error(
                        "%s: its failure could not be recorded: %s", base.method, record_error
                    )
    results = {r.label: r.dir / "result.json" for r in targets if (r.dir / "result.json").exists()}
    report = None
    if "report" in selected and results:
        stage = ReportStage()
        start = time.perf_counter()
        report = stage.run(job)
        mark_done(
            stage.out_dir(job), "report", "", time.perf_counter() - start,
            report_md=str(report["report_md"]), n_runs=report["n_runs"],
        )  # fmt: skip
        runner.ran.append("report")
    out = {
        "methods": methods, "results": results, "failed": failed, "ran": runner.ran,
        "skipped": runner.skipped, "shared": runner.shared, "report": report,
    }  # fmt: skip
    if failed:
        lines = "; ".join(f"{m}: {e}" for m, e in failed.items())
        raise PipelineError(f"{len(failed)} of {len(methods)} methods failed: {lines}", out)
    return out
