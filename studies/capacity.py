"""The capacity study (issue 18): CRR-GT against BC on all solved episodes and BC on D_E,
per task, net size and seed; starts the study or continues it where it stopped.

    python studies/capacity.py                       # the whole study, two jobs at a time
    python studies/capacity.py --dry-run             # print the commands, run nothing
    python studies/capacity.py --tasks lift --nets 256x2,512x3 --seeds 0 1 2
    python studies/capacity.py --generate --nets 256x2 --records results/capacity  # a fresh machine
    srl-report --capacity runs/capacity              # the table (srl.report.capacity)

For each task, net size (``WIDTHxDEPTH``: ``512x3`` is ``agent.model.hidden_dims=[512,512,512]``
for the actor and the critic) and seed, three ``srl-train`` runs (``scale=cpu``,
``train.threads=1``, ``resume=true``) in ``<out>/<task>/<method>-<net>-s<seed>/``:

- ``crr_gt``: ``agent=crr_mc reward=gt obs=features`` on the dataset's ground-truth copy
  (made once per task, before any job, in ``<out>/<task>/gt-dataset``: two jobs at a time
  must not both write it);
- ``bc_solved``: ``agent=bc`` on every solved episode (the hidden ``gt_solved``; the ids in
  ``<out>/<task>/solved.json``), what imitation alone can reach on the data;
- ``bc_de``: ``agent=bc`` on D_E, the demonstrations the simulated annotators give
  (:func:`srl.data.annotate` with the run's seed and its defaults, the paper's p = 1/16 and
  V of 2.5%, which the records were made with, not ``scale=cpu``'s raised amounts;
  ``<out>/<task>/annotations-s<seed>.json``).

With ``--methods crr_gt_embedding crr_gt_keypoints crr_gt_state`` (not in the default), pixel policies
beside them: CRR-GT with ``obs=embedding obs.env=both`` on the ground-truth copy of the
task's ``both`` dataset (the same episodes with both cameras,
``<out>/<task>/gt-both-dataset``), reading the cameras through a frozen encoder made once
per task (:data:`ENCODERS`), whose embedding cache is computed before any run
(:func:`prepare_encoder`):

- ``crr_gt_embedding``: the encoder is srl-reward's learned ground truth on pixels
  (:data:`ENCODER_REWARD`, seed :data:`ENCODER_SEED`; ``<out>/<task>/encoder/``), the trunk
  of a success classifier;
- ``crr_gt_keypoints``: the encoder is srl-encoder's label-free keypoints, trained on the
  dataset's frames alone (``<out>/<task>/encoder-keypoints/``);
- ``crr_gt_state``: the encoder is srl-encoder's state-regression encoder, trained to read
  the dataset's stored object features from the frames (``<out>/<task>/encoder-state/``):
  the simulator's state enters its training, so it bounds what a frozen encoder can give
  the policy rather than being a method for a real robot's log.

The report's pixel table sets each against ``crr_gt`` on features (issue 18's 0.8x).

**Selection and report seeds.** Every evaluation during training (``summary.json``,
``eval.jsonl``) runs on the selection env seed (``train.eval_seed=2000``): only these may
choose a net size. The reported figure is the final weights on ``--report-episodes`` (50)
episodes of the report env seed (1000, srl's default ``train.eval_seed``), by ``srl-eval``,
written beside the run as ``eval_final_50ep_seed1000.json``. ``<out>/study.json`` records
which seed is which, the datasets' content hashes, the command and the commit.

**The width/depth rule** (:func:`srl.report.capacity.choose_net`, applied by the report):
the net size with the highest mean selection-seed success of CRR-GT over all tasks (each
task's mean over its seeds' final training evaluation), among those whose CRR-GT reaches at
least 0.9x BC on all solved episodes with the same nets on every task, both on the selection
env seed; one choice for all tasks; if none meets the bar, the highest mean; ties go to the
smaller net. ``--nets 512x3`` in a later start adds a size to the same study.

A job whose ``summary.json`` and report evaluation exist is skipped; one with only
``summary.json`` gets its report evaluation.

**Records, for a study over many sittings.** ``--records DIR`` (e.g. ``results/capacity``, a
folder version control keeps) copies each job's records (:mod:`srl.records`: its config,
``summary.json``, evaluations and failure; never weights or data) into
``DIR/<task>/<run>/`` as it ends, and ``DIR/study.json``; a job whose report evaluation is in
``DIR`` is skipped even where ``--out`` is empty (a fresh machine), and
``srl-report --capacity DIR`` makes the table from the records alone; ``--generate`` first
makes the datasets that are missing (``srl-generate task=<task> obs=features
scale=<data-scale>``, about 10 minutes each on both cores here). ``--save-records`` only
copies what ``--out`` holds into ``DIR`` (e.g. after ``studies/failure_modes.py``) and exits.
A later start on a dataset made with other generator settings than the study's is refused;
one with the same settings but another content hash (regenerated on another machine, or
after a code change that moves the floating point) is said and recorded
(:func:`check_dataset`).

A failed command writes ``failed.json`` (the stage, its exit status, the command) beside its
log (``train.log``, ``eval.log``) and the others go on; running the study again retries it
(``resume=true`` continues its training). Reads the hidden ground truth (``gt_solved``) on
purpose, as BC-solved needs it.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from srl.data import TrajectoryDataset, annotate
from srl.data.annotate import SupervisionConfig
from srl.pipeline.cache import git_revision
from srl.pipeline.records import unpinned_hint
from srl.records import RecordError, save_records
from srl.report.capacity import (
    ALL_METHODS,
    FAILED,
    METHODS,
    PIXEL_METHODS,
    REPORT_SEED,
    STUDY_FILE,
    WIDTH_RULE,
    parse_net,
    report_eval_name,
    run_name,
)

TASKS = ("box", "insertion", "slide", "stack_banana", "lift")
NETS = ("256x2", "512x3")
SELECTION_SEED = 2000
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
#: The frozen encoder of ``crr_gt_embedding``, one per task: srl-reward's learned ground
#: truth (a pixel classifier of success trained on the true labels of D minus V: the same
#: supervision as CRR-GT's), on the task's ``both`` dataset, with this seed.
#: The encoder's srl-reward settings; V pinned at the paper's 2.5% of D, the share the
#: study's encoders were made with (scale=cpu's V is 10% since).
ENCODER_REWARD = (
    "reward=gt", "reward.learned=true", "reward.relabel=false",
    "supervision.validation_fraction=0.025",
)  # fmt: skip
ENCODER_SEED = 0


@dataclass
class Job:
    """One run of the study: where it goes and the two commands that make it."""

    task: str
    method: str
    net: str
    seed: int
    run_dir: Path
    train: list[str]
    evaluate: list[str]
    inputs: dict[str, Path] = field(default_factory=dict)  # files the runner writes first

    @property
    def name(self) -> str:
        return f"{self.task}/{self.run_dir.name}"

    def records_dir(self, records: Path | None) -> Path | None:
        """Where this job's records go under the study's records folder (``None``: none)."""
        return None if records is None else records / self.task / self.run_dir.name

    def state(self, report_file: str, records: Path | None = None) -> str:
        """``done`` (report evaluation written, in the run or in its records), ``trained``
        (summary.json only: the weights are in the run) or ``todo``."""
        saved = self.records_dir(records)
        if (self.run_dir / report_file).is_file() or (saved and (saved / report_file).is_file()):
            return "done"
        if (self.run_dir / "summary.json").is_file():
            return "trained"
        return "todo"


def dataset_path(data_root: Path, task: str, data_scale: str, obs: str = "features") -> Path:
    """The study's dataset of ``task``: ``<data_root>/<task>-<obs>-<data_scale>-seed0``
    (``obs="both"``: the same episodes with both cameras, for ``crr_gt_embedding``)."""
    return data_root / f"{task}-{obs}-{data_scale}-seed0"


def job_obs(method: str) -> tuple[str, str]:
    """``(dataset, obs)``: the dataset a method's runs read (``both`` for the pixel policy,
    else ``features``) and their ``obs=`` group (``embedding`` for the pixel policy)."""
    return ("both", "embedding") if method in PIXEL_METHODS else ("features", "features")


@functools.cache
def encoder_run_name() -> str:
    """The folder srl-reward writes the reward-net encoder's model into, inside
    ``<task>/encoder``: ``reward_dir_name`` of its config, as srl-reward names it."""
    from srl.config import compose
    from srl.jobs.reward import reward_dir_name

    return reward_dir_name(compose(list(ENCODER_REWARD)))


class RewardNetEncoder:
    """``crr_gt_embedding``'s encoder: srl-reward's learned ground truth on pixels (the
    trunk of a success classifier trained on the true labels of D minus V: the supervision
    CRR-GT has), run into ``<task>/encoder``."""

    model_file = "reward_model.pt"
    description = (
        "srl-reward's learned ground truth on pixels (`reward=gt reward.learned=true`: a "
        "success classifier on the true labels of D minus V, the supervision CRR-GT has), "
        f"seed {ENCODER_SEED}, `<task>/encoder/`"
    )

    def model_dir(self, task_dir: Path) -> Path:
        return task_dir / "encoder" / encoder_run_name()

    def log(self, task_dir: Path) -> Path:
        return task_dir / "encoder" / "reward.log"

    def command(self, task: str, args: argparse.Namespace) -> list[str]:
        dataset = dataset_path(args.data_root, task, args.data_scale, "both")
        return [
            "srl-reward", f"task={task}", "obs=both", f"scale={args.scale}",
            f"seed={ENCODER_SEED}", f"data.root={dataset.parent}", f"data.name={dataset.name}",
            *ENCODER_REWARD, "reward.progress=false",
            f"hydra.run.dir={args.out / task / 'encoder'}",
        ]  # fmt: skip


class SrlEncoder:
    """A pixel method's encoder made by ``srl-encoder --method <method>`` on the ``both``
    dataset's frames, seed :data:`ENCODER_SEED`, into ``<task>/<folder>``."""

    model_file = "encoder.pt"

    def __init__(self, method: str, folder: str, description: str) -> None:
        self.method, self.folder = method, folder
        self.description = f"{description}, seed {ENCODER_SEED}, `<task>/{folder}/`"

    def model_dir(self, task_dir: Path) -> Path:
        return task_dir / self.folder

    def log(self, task_dir: Path) -> Path:
        return self.model_dir(task_dir) / "encoder.log"

    def command(self, task: str, args: argparse.Namespace) -> list[str]:
        dataset = dataset_path(args.data_root, task, args.data_scale, "both")
        steps = [] if args.encoder_steps is None else ["--steps", str(args.encoder_steps)]
        return [
            "srl-encoder", str(dataset), "--method", self.method,
            "--out", str(self.model_dir(args.out / task)), "--seed", str(ENCODER_SEED),
            "--threads", "1", *steps,
        ]  # fmt: skip


#: Each pixel method's frozen encoder, made once per task.
ENCODERS = {
    "crr_gt_embedding": RewardNetEncoder(),
    "crr_gt_keypoints": SrlEncoder(
        "keypoints", "encoder-keypoints",
        "srl-encoder's label-free keypoints (16 image points per camera, learned by "
        "reconstructing the frames; no labels), its defaults",
    ),
    "crr_gt_state": SrlEncoder(
        "state", "encoder-state",
        "srl-encoder's state-regression encoder (the reward nets' pixel encoder trained to "
        "regress the dataset's stored object features, the simulator's state, from the "
        "cameras: a bound on what a frozen encoder can hand the policy, not a method for "
        "real data), its defaults",
    ),
}  # fmt: skip


def hidden_dims(net: str) -> str:
    """``"512x3"`` as the override value ``[512,512,512]``."""
    return "[" + ",".join(map(str, parse_net(net))) + "]"


def build_jobs(args: argparse.Namespace) -> list[Job]:
    """Every job of the study, seed-major (a partial study has whole seeds), in run order."""
    jobs = []
    for seed in args.seeds:
        for task in args.tasks:
            task_dir = args.out / task
            for net in args.nets:
                for method in args.methods:
                    run_dir = task_dir / run_name(method, net, seed)
                    kind, obs = job_obs(method)
                    dataset = dataset_path(args.data_root, task, args.data_scale, kind)
                    common = [
                        f"task={task}", f"obs={obs}", f"scale={args.scale}", f"seed={seed}",
                        f"train.dataset={dataset}", f"agent.model.hidden_dims={hidden_dims(net)}",
                        f"train.eval_seed={args.selection_seed}", "train.threads=1",
                        "train.progress=false", "resume=true",
                    ]  # fmt: skip
                    inputs = {}
                    if method == "crr_gt":
                        gt_dir = task_dir / "gt-dataset"
                        specific = ["agent=crr_mc", "reward=gt", f"train.gt_dir={gt_dir}"]
                        inputs["gt"] = gt_dir
                    elif method in PIXEL_METHODS:
                        gt_dir = task_dir / "gt-both-dataset"
                        encoder = ENCODERS[method].model_dir(task_dir)
                        inputs |= {"gt": gt_dir, "encoder": encoder}
                        specific = [
                            "agent=crr_mc", "reward=gt", f"train.gt_dir={gt_dir}",
                            f"obs.encoder='{encoder}'",  # quoted: the folder's name has , and =
                            "obs.env=both",  # the both dataset: the feature study's episodes
                        ]  # fmt: skip
                    elif method == "bc_solved":
                        inputs["episodes"] = task_dir / "solved.json"
                        specific = ["agent=bc", f"train.episodes={inputs['episodes']}"]
                    else:
                        inputs["episodes"] = task_dir / f"annotations-s{seed}.json"
                        specific = ["agent=bc", f"train.episodes={inputs['episodes']}"]
                    train = [
                        "srl-train", *specific, *common, *args.override,
                        f"hydra.run.dir={run_dir}",
                    ]  # fmt: skip
                    evaluate = [
                        "srl-eval", str(run_dir), "--episodes", str(args.report_episodes),
                        "--seed", str(args.report_seed),
                    ]  # fmt: skip
                    jobs.append(Job(task, method, net, seed, run_dir, train, evaluate, inputs))
    return jobs


def prepare_inputs(jobs: list[Job], args: argparse.Namespace) -> dict[str, str]:
    """Writes what the jobs read, once, before any runs: the ground-truth copies, the
    solved episodes' ids and the annotators' D_E (never into the dataset).

    Returns:
        The jobs whose input could not be made, by name, with the error (e.g. no
        successful episode drawn into D_E): they are recorded as failed, the others run.
    """
    from srl.rewards.relabel import ground_truth_relabelled

    problems = {}
    encoders: dict[Path, EncoderError | None] = {}  # made, checked or failed: once a task
    for job in jobs:
        dataset = dataset_path(args.data_root, job.task, args.data_scale, job_obs(job.method)[0])
        try:
            if "gt" in job.inputs and not (job.inputs["gt"] / "manifest.json").is_file():
                print(f"ground-truth copy of {dataset} -> {job.inputs['gt']}", flush=True)
                ground_truth_relabelled(dataset, job.inputs["gt"])
            if "encoder" in job.inputs:
                encoder = job.inputs["encoder"]
                if encoder not in encoders:
                    try:
                        prepare_encoder(job, args)
                        encoders[encoder] = None
                    except EncoderError as error:
                        encoders[encoder] = error
                if encoders[encoder] is not None:  # failed for an earlier seed: not retried
                    raise encoders[encoder]
            target = job.inputs.get("episodes")
            if target is None or target.is_file():
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            if job.method == "bc_solved":
                gt = TrajectoryDataset(dataset, with_ground_truth=True, check_values=False)
                solved = gt.episodes.get("gt_solved").reshape(-1).bool()
                target.write_text(json.dumps(solved.nonzero().reshape(-1).tolist()))
            else:  # D_E of annotate() with the run's seed at the paper's p and V
                supervision = SupervisionConfig()
                annotate(dataset, seed=job.seed, **supervision.kwargs()).save(target)
        except (OSError, ValueError) as error:  # AnnotationError is a ValueError
            problems[job.name] = f"{type(error).__name__}: {error}"
    return problems


class EncoderError(ValueError):
    """A task's frozen encoder could not be made (its srl-reward or srl-encoder run failed)."""


def prepare_encoder(job: Job, args: argparse.Namespace) -> None:
    """Makes the task's frozen encoder of the job's method once (:data:`ENCODERS`: its
    srl-reward or srl-encoder run, on one thread, logged beside it), then the embedding
    cache of the ground-truth copy the runs train on: computed here, before any run, since
    two runs at a time must not both write it. Reused on a later start (the cache is
    checked, not recomputed).

    Raises:
        EncoderError: the encoder's run failed (naming its log).
    """
    from srl.jobs.embeddings import embedding_cache

    maker, task_dir = ENCODERS[job.method], args.out / job.task
    encoder = job.inputs["encoder"]
    if not (encoder / maker.model_file).is_file():
        command = maker.command(job.task, args)
        log = maker.log(task_dir)
        log.parent.mkdir(parents=True, exist_ok=True)
        print(f"{job.task}: frozen encoder: {shlex.join(command)}", flush=True)
        env = {**os.environ, **dict.fromkeys(THREAD_VARIABLES, "1")}
        code = _run(command, log, env)
        if code != 0 or not (encoder / maker.model_file).is_file():
            raise EncoderError(f"the encoder's {command[0]} run failed (exit status {code}; {log})")
    if args.records is not None:  # the encoder's scores and config, not its weights
        try:
            save_records(encoder, args.records / job.task / encoder.relative_to(task_dir))
        except RecordError as error:
            print(f"records: {job.task} encoder: {error}", file=sys.stderr, flush=True)
    embedding_cache(job.inputs["gt"], encoder)


def record_failure(
    job: Job,
    stage: str,
    reason: str,
    *,
    command: str = "",
    log: str = "",
    returncode: int | None = None,
    seconds: float | None = None,
) -> None:
    """``failed.json`` in the job's folder: the stage, why, and where its log is."""
    job.run_dir.mkdir(parents=True, exist_ok=True)
    failure = {
        "stage": stage, "reason": reason, "returncode": returncode, "command": command,
        "log": log, "seconds": seconds,
    }  # fmt: skip
    (job.run_dir / FAILED).write_text(json.dumps(failure, indent=1))


def _union(old: list, new: list) -> list:
    return old + [item for item in new if item not in old]


def study_datasets(args: argparse.Namespace) -> list[tuple[str, str, Path]]:
    """``(task, obs, path)`` of every dataset the study's methods read."""
    kinds = sorted({job_obs(method)[0] for method in args.methods}, reverse=True)  # features first
    return [(task, obs, dataset_path(args.data_root, task, args.data_scale, obs))
            for task in args.tasks for obs in kinds]  # fmt: skip


def check_dataset(
    dataset: Path, before: dict | None, task: str, data_scale: str, obs: str = "features"
) -> dict:
    """``study.json``'s entry for ``task``'s dataset, after checking it against the study's.

    The same generator settings (the manifest's ``generator``: task, episodes, seed,
    behaviour mix...) are the same dataset for the study. Its content hash may still differ
    from the one recorded when it was regenerated on another machine or after a code change
    that moves the floating point (box regenerated on an AVX2 machine at ``f88768d`` has
    291,866 steps; the table of docs/results/datasets.md, older code on an AMX machine,
    291,647). That is said and every hash is kept (``content_hashes``; each run's
    ``summary.json`` has its own ``dataset_hash``). A dataset whose content hash the study
    holds is its dataset whatever its generator says (e.g. ``workers``, which names how it
    was written, not what it holds, when the bytes are the same).

    Raises:
        SystemExit: other generator settings than the study's, naming the manifest.
    """
    manifest_path = dataset / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    content_hash, generator = manifest.get("content_hash"), manifest.get("generator")
    entry = dict(before or {})
    hashes = entry.get("content_hashes") or [h for h in [entry.get("content_hash")] if h]
    if content_hash in hashes:  # the very bytes of the study's runs, however written
        return {**entry, "path": str(dataset), "content_hash": content_hash}
    if before and before.get("generator") not in (None, generator):
        sys.exit(
            f"capacity: {manifest_path} was generated with other settings than the study's "
            f"{task} dataset (its manifest's generator: {generator}; the study's: "
            f"{before['generator']}): generate it as the study did (srl-generate task={task} "
            f"obs={obs} scale={data_scale}) or start another study (another --out and "
            "--records)"
        )
    if hashes:
        print(
            f"capacity: {manifest_path} has content hash {content_hash[:12]}, not the "
            f"{', '.join(h[:12] for h in hashes)} of the study's earlier {task} runs: the "
            f"same generator settings, regenerated (on another machine?); both are "
            f"recorded.{unpinned_hint(dataset)}",
            file=sys.stderr, flush=True,
        )  # fmt: skip
    entry.update(
        path=str(dataset), content_hash=content_hash, generator=generator,
        content_hashes=[*hashes, content_hash] if content_hash not in hashes else hashes,
    )  # fmt: skip
    return entry


def read_study(args: argparse.Namespace) -> dict:
    """The study's ``study.json``: the records folder's if it has one (it outlives ``--out``
    on a fresh machine), else ``--out``'s, else ``{}``."""
    for folder in (args.records, args.out):
        if folder is not None and (folder / STUDY_FILE).is_file():
            return json.loads((folder / STUDY_FILE).read_text())
    return {}


def write_study(jobs: list[Job], args: argparse.Namespace, argv: list[str]) -> None:
    """``<out>/study.json``: which env seed selects and which reports, the rule, the
    datasets' content hashes, and every start's command and commit. A later start with
    other tasks, nets or seeds adds them (the table's rows are the union).

    Written into ``--out`` and, with ``--records``, into the records folder.

    Raises:
        SystemExit: the folder's study used other seeds, episodes or scale, or a dataset
            made with other generator settings (its runs and these would not be
            comparable).
    """
    path = args.out / STUDY_FILE
    study = read_study(args)
    fixed = {
        "selection_seed": args.selection_seed, "report_seed": args.report_seed,
        "report_episodes": args.report_episodes, "scale": args.scale,
        "overrides": list(args.override),
    }  # fmt: skip
    clash = {k: (study[k], v) for k, v in fixed.items() if k in study and study[k] != v}
    if clash:
        shown = "; ".join(f"{k}: {old!r} there, {new!r} now" for k, (old, new) in clash.items())
        sys.exit(f"capacity: {path} is a study with other settings ({shown}); use another --out")
    for task, obs, dataset in study_datasets(args):
        key = task if obs == "features" else f"{task}-{obs}"
        study.setdefault("datasets", {})[key] = check_dataset(
            dataset, study.get("datasets", {}).get(key), task, args.data_scale, obs
        )
    pixel = [m for m in PIXEL_METHODS if m in args.methods]
    if pixel:
        study.setdefault("encoders", {}).update({
            m: {"description": ENCODERS[m].description,
                "command": shlex.join(ENCODERS[m].command("<task>", args))}
            for m in pixel
        })  # fmt: skip
    study.update(fixed)
    study["selection"] = (
        "train.eval_seed of every run: summary.json's evaluations (the rule reads them)"
    )
    study["report"] = (
        f"srl-eval of final.pt: {report_eval_name(args.report_episodes, args.report_seed)}"
    )
    study["rule"] = WIDTH_RULE
    for key, values in (("tasks", args.tasks), ("nets", args.nets), ("seeds", args.seeds),
                        ("methods", args.methods)):  # fmt: skip
        study[key] = _union(study.get(key, []), list(values))
    study.setdefault("starts", []).append({
        "command": shlex.join(["python", "studies/capacity.py", *argv]),
        "commit": git_revision(), "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
    })  # fmt: skip
    study["command"], study["commit"] = study["starts"][0]["command"], study["starts"][-1]["commit"]
    study.setdefault("jobs", {}).update(
        {job.name: {"train": shlex.join(job.train), "evaluate": shlex.join(job.evaluate)}
         for job in jobs}
    )  # fmt: skip
    text = json.dumps(study, indent=1)
    for folder in (args.out, args.records):
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            (folder / STUDY_FILE).write_text(text)


def keep_records(job: Job, records: Path | None) -> None:
    """Copies the job's records into the study's records folder (a no-op without one); a
    record that cannot be saved is said, not fatal: the run itself is intact."""
    saved = job.records_dir(records)
    if saved is None or not job.run_dir.is_dir():
        return
    try:
        save_records(job.run_dir, saved)
    except RecordError as error:
        print(f"records: {job.name}: {error}", file=sys.stderr, flush=True)


def _run(command: list[str], log: Path, env: dict[str, str]) -> int:
    with open(log, "a") as handle:
        handle.write(f"$ {shlex.join(command)}\n")
        handle.flush()
        return subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, env=env).returncode


def run_job(job: Job, report_file: str, records: Path | None = None) -> str:
    """Trains (unless ``summary.json`` is there) and evaluates on the report seed; returns
    ``done``, ``skipped`` or ``failed`` (then ``failed.json`` names the stage). Either way
    its records then go into ``records`` (if given)."""
    state = job.state(report_file, records)
    if state == "done":
        return "skipped"
    outcome = _train_and_evaluate(job, state, report_file)
    keep_records(job, records)
    return outcome


def _train_and_evaluate(job: Job, state: str, report_file: str) -> str:
    job.run_dir.mkdir(parents=True, exist_ok=True)
    (job.run_dir / FAILED).unlink(missing_ok=True)
    env = {**os.environ, **dict.fromkeys(THREAD_VARIABLES, "1")}
    stages = [("evaluate", job.evaluate, "eval.log")]
    if state == "todo":
        stages.insert(0, ("train", job.train, "train.log"))
    for stage, command, log in stages:
        started = time.time()
        code = _run(command, job.run_dir / log, env)
        if code != 0:
            record_failure(
                job, stage, f"exit status {code}", command=shlex.join(command), log=log,
                returncode=code, seconds=round(time.time() - started, 1),
            )  # fmt: skip
            return "failed"
    return "done"


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument(
        "--nets", type=lambda s: s.split(","), default=list(NETS),
        help="WIDTHxDEPTH sizes, comma-separated (default: 256x2,512x3)",
    )  # fmt: skip
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--methods", nargs="+", default=list(METHODS), choices=ALL_METHODS,
        help=f"default: {' '.join(METHODS)}; {', '.join(PIXEL_METHODS)}: CRR-GT on a frozen "
        "pixel encoder's embedding (obs=embedding; a reward net's trunk, label-free "
        "keypoints, or the state-regression encoder), on the task's both dataset",
    )  # fmt: skip
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (default: 2)")
    parser.add_argument("--data-root", type=Path, default=Path("data"))
    parser.add_argument(
        "--data-scale", default="cpu", help="the datasets' scale in their names (default: cpu)"
    )
    parser.add_argument("--scale", default="cpu", help="srl-train's scale (default: cpu)")
    parser.add_argument("--out", type=Path, default=Path("runs/capacity"))
    parser.add_argument("--selection-seed", type=int, default=SELECTION_SEED)
    parser.add_argument("--report-seed", type=int, default=REPORT_SEED)
    parser.add_argument("--report-episodes", type=int, default=50)
    parser.add_argument(
        "--override", action="append", default=[], metavar="KEY=VALUE",
        help="an srl-train override for every run (repeatable), e.g. train.steps=200",
    )  # fmt: skip
    parser.add_argument(
        "--records", type=Path, default=None, metavar="DIR",
        help="keep each job's records (no weights) in DIR and skip the jobs they say are "
        "finished, e.g. results/capacity (a folder git keeps)",
    )  # fmt: skip
    parser.add_argument(
        "--save-records", action="store_true",
        help="copy the records of every run in --out into --records, then exit",
    )  # fmt: skip
    parser.add_argument(
        "--generate", action="store_true",
        help="generate the missing datasets first (srl-generate, obs=features, or obs=both "
        "for the pixel methods; --data-scale)",
    )  # fmt: skip
    parser.add_argument(
        "--encoder-steps", type=int, default=None,
        help="crr_gt_keypoints, crr_gt_state: srl-encoder's --steps (default: its own)",
    )  # fmt: skip
    parser.add_argument("--dry-run", action="store_true", help="print the commands only")
    args = parser.parse_args(argv)
    for net in args.nets:
        try:
            parse_net(net)
        except ValueError as error:
            parser.error(str(error))
    if args.selection_seed == args.report_seed:
        parser.error(
            "--selection-seed and --report-seed must differ: the rule may not see the report"
        )
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    if args.save_records and args.records is None:
        parser.error("--save-records needs --records DIR")
    return args


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    jobs = build_jobs(args)
    report_file = report_eval_name(args.report_episodes, args.report_seed)
    if args.save_records:
        found = [job for job in jobs if job.run_dir.is_dir()]
        for job in found:
            keep_records(job, args.records)
        study = args.out / STUDY_FILE
        if study.is_file() and not (args.records / STUDY_FILE).is_file():  # never over one
            args.records.mkdir(parents=True, exist_ok=True)
            (args.records / STUDY_FILE).write_bytes(study.read_bytes())
        print(f"records of {len(found)} runs of {args.out} in {args.records}")
        return 0
    if args.dry_run:
        for job in jobs:
            state = job.state(report_file, args.records)
            print(f"# {job.name}: {state}")
            if state == "todo":
                print(shlex.join(job.train))
            if state != "done":
                print(shlex.join(job.evaluate))
        return 0
    missing = [(task, obs, path) for task, obs, path in study_datasets(args)
               if not (path / "manifest.json").is_file()]  # fmt: skip
    if missing and args.generate:
        from srl.jobs import generate_dataset

        for task, obs, path in missing:
            print(f"generating {path}", flush=True)
            generate_dataset(task, obs=obs, scale=args.data_scale, root=args.data_root)
        missing = []
    if missing:
        shown = ", ".join(str(path) for _, _, path in missing)
        print(f"capacity: no dataset at {shown} (srl-generate one, or --generate)", file=sys.stderr)
        return 2
    todo = [job for job in jobs if job.state(report_file, args.records) != "done"]
    write_study(jobs, args, argv)
    problems = prepare_inputs(todo, args)
    finished = len(jobs) - len(todo)
    print(f"{len(jobs)} jobs, {finished} finished, {len(todo)} to run", flush=True)
    outcomes: dict[str, list[str]] = {"done": [], "skipped": [], "failed": []}
    for job in todo:
        if job.name in problems:
            record_failure(job, "prepare", problems[job.name])
            keep_records(job, args.records)
            outcomes["failed"].append(job.name)
            print(f"failed: {job.name}: {problems[job.name]}", flush=True)
    todo = [job for job in todo if job.name not in problems]

    def one(job: Job) -> None:
        outcome = run_job(job, report_file, args.records)
        outcomes[outcome].append(job.name)
        print(f"{outcome}: {job.name}", flush=True)

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        list(pool.map(one, todo))
    print(
        f"{len(outcomes['done'])} done, {finished} already finished, "
        f"{len(outcomes['failed'])} failed"
        + "".join(f"\n  failed: {n}" for n in outcomes["failed"])
    )
    return 1 if outcomes["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
