"""The ``result.json`` a pipeline job writes per method, validated, and discovery under a
root: the results, and the jobs and methods that failed or left none.

Schema 1 is the contract between ``srl-pipeline`` (writer) and ``srl-report`` (reader).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "AGENTS",
    "CANDIDATES_DIR",
    "METHODS",
    "QUALITY_METRICS",
    "SCHEMA_VERSION",
    "SUPERVISIONS",
    "Incomplete",
    "FIXED_REWARD_METHODS",
    "distinct_policies",
    "one_relabelling",
    "ResultError",
    "RunResult",
    "find_incomplete",
    "find_results",
    "load_result",
    "parse_result",
]

SCHEMA_VERSION = 1
# Paper order (Table 1): references first, then episode-level, then timestep-level methods,
# then our baselines. srl.config.METHODS in the same order: the layers keep the report from
# importing the config (tests/report/test_results.py checks that the two agree).
METHODS: tuple[str, ...] = (
    "gt",
    "bc",
    "sqil",
    "oril",
    "tgr",
    "tgr_i",
    "sup_demo",
    "sup_and_flat",
    "constant",
    "gt_demos",
    "oril_i",
    "ot",
    "tgr_and_sup",
)
REFERENCE_METHODS: tuple[str, ...] = ("gt", "bc")
#: Methods whose reward is fixed by the labels, not learned: the true reward, BC (none),
#: SQIL's lookup of D_E, a constant, the true reward on D_E only. Their scores on V are no
#: model's, so the reward metric against return (Fig. 5, claim 5) leaves them out.
FIXED_REWARD_METHODS: tuple[str, ...] = ("gt", "bc", "sqil", "constant", "gt_demos")
AGENTS: tuple[str, ...] = ("crr", "crr_mc", "bc", "d4pg")
#: ``active_<chooser>``: supervision=active (its ``budget`` is the episodes shown;
#: srl.data.annotate.SupervisionConfig.result_tag). ``mixed`` is named with its share and
#: cost (:data:`MIXED_TAG`).
SUPERVISIONS: tuple[str, ...] = (
    "episode", "timestep", "active_disagreement", "active_random",
)  # fmt: skip
#: supervision=mixed as results name it: ``mixed_f<timestep_share>_k<timestep_cost>``.
MIXED_TAG = re.compile(r"mixed_f[0-9.e-]+_k[0-9.e+]+")
QUALITY_METRICS: tuple[str, ...] = ("auc_pr", "precision", "recall", "f_score", "roc_auc")


class ResultError(ValueError):
    """A ``result.json`` that is unreadable or breaks the schema; the message names file and key."""


@dataclass(frozen=True)
class RunResult:
    """One method's run of one pipeline job, as read from its ``result.json``."""

    path: Path
    task: str
    obs_reward: str
    obs_policy: str
    method: str
    agent: str
    supervision: str
    budget: int
    seed: int
    scale: str
    reward_quality: dict[str, float] | None
    reward_iterations: list[dict[str, float]] | None
    evaluations: list[dict[str, float]]
    final: dict[str, float]
    train_dir: str
    reward_dir: str | None
    #: the evaluation ``final`` is from: ``{"episodes", "seed"}`` of the pipeline's report
    #: evaluation; ``None``: the last training evaluation (and in result files before it).
    report: dict[str, int] | None = None
    #: model selection (``pipeline.select``): the V metric whose best candidate this run's
    #: reward model is, and the setting that won; ``None`` without selection.
    selected_by: str | None = None
    setting: dict[str, Any] | None = None
    #: off-policy evaluation (``pipeline.ope``): ``{"fqe", "signal", ...}``, the ope stage's
    #: normalised FQE estimate and the reward it was fitted on; ``None`` without it.
    ope: dict[str, Any] | None = None
    #: the relabelling's ``[R >= threshold]`` (``reward.threshold``); ``None``: R itself
    #: (and in result files before it).
    threshold: float | None = None

    @property
    def relabel(self) -> str:
        """How the policy's data was relabelled: ``"R"`` or ``"[R>=<threshold>]"``."""
        return "R" if self.threshold is None else f"[R>={self.threshold:g}]"


def _supervision(c: _Checker, data: Mapping[str, Any]) -> str:
    value = c.string(data, "supervision")
    if value not in SUPERVISIONS and not MIXED_TAG.fullmatch(value):
        raise c.fail(
            "supervision",
            f"must be one of {list(SUPERVISIONS)} or mixed_f<share>_k<cost>, got {value!r}",
        )
    return value


#: The folder of a method's reward-model candidates under model selection: they train
#: reward models only, so they leave no result.json and are not incomplete.
CANDIDATES_DIR = "candidates"


class _Checker:
    """Type checks that raise a :class:`ResultError` naming the file and the key path."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, problem: str) -> ResultError:
        return ResultError(f"{self.path}: key {key!r} {problem}")

    def get(self, obj: Mapping[str, Any], key: str, where: str) -> Any:
        if key not in obj:
            raise self.fail(where + key, "is missing")
        return obj[key]

    def string(self, obj: Mapping[str, Any], key: str, where: str = "", choices=None) -> str:
        value = self.get(obj, key, where)
        if not isinstance(value, str) or not value:
            raise self.fail(where + key, f"must be a non-empty string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(where + key, f"must be one of {list(choices)}, got {value!r}")
        return value

    def integer(self, obj: Mapping[str, Any], key: str, where: str = "") -> int:
        value = self.get(obj, key, where)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where + key, f"must be an integer, got {value!r}")
        return value

    def number(self, obj: Mapping[str, Any], key: str, where: str = "") -> float:
        value = self.get(obj, key, where)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self.fail(where + key, f"must be a finite number, got {value!r}")
        return float(value)

    def mapping(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be an object, got {type(value).__name__}")
        return value

    def items(self, value: Any, key: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(key, f"must be a list, got {type(value).__name__}")
        return value


def parse_result(data: Any, path: Path) -> RunResult:
    """Validates a decoded ``result.json`` (schema version, required keys, types).

    Raises:
        ResultError: naming ``path`` and the first offending key.
    """
    c = _Checker(path)
    data = c.mapping(data, "<top level>")
    version = c.get(data, "schema", "")
    if version != SCHEMA_VERSION:
        raise c.fail(
            "schema", f"must be {SCHEMA_VERSION} (the version srl-report reads), got {version!r}"
        )

    quality = c.get(data, "reward_quality", "")
    if quality is not None:
        c.mapping(quality, "reward_quality")
        quality = {m: c.number(quality, m, "reward_quality.") for m in QUALITY_METRICS}

    iterations = c.get(data, "reward_iterations", "")
    if iterations is not None:
        parsed = []
        for i, entry in enumerate(c.items(iterations, "reward_iterations")):
            where = f"reward_iterations[{i}]."
            entry = c.mapping(entry, where[:-1])
            row: dict[str, float] = {"iteration": c.integer(entry, "iteration", where)}
            row["auc_pr"] = c.number(entry, "auc_pr", where)
            for m in QUALITY_METRICS:
                if m in entry and m != "auc_pr":
                    row[m] = c.number(entry, m, where)
            parsed.append(row)
        iterations = parsed

    evaluations = []
    for i, entry in enumerate(c.items(c.get(data, "evaluations", ""), "evaluations")):
        where = f"evaluations[{i}]."
        entry = c.mapping(entry, where[:-1])
        evaluations.append(
            {
                "step": c.integer(entry, "step", where),
                "success_rate": c.number(entry, "success_rate", where),
                "return": c.number(entry, "return", where),
            }
        )
    final = c.mapping(c.get(data, "final", ""), "final")
    final = {k: c.number(final, k, "final.") for k in ("success_rate", "return")}

    report = data.get("report")  # optional: result files before it have none
    if report is not None:
        report = c.mapping(report, "report")
        report = {k: c.integer(report, k, "report.") for k in ("episodes", "seed")}

    selected_by = data.get("selected_by")  # optional: result files before selection have none
    if selected_by is not None:
        selected_by = c.string(data, "selected_by", choices=QUALITY_METRICS)
    setting = None
    if data.get("selection") is not None:
        selection = c.mapping(data["selection"], "selection")
        setting = dict(c.mapping(c.get(selection, "setting", "selection."), "selection.setting"))
    if (selected_by is None) != (setting is None):
        raise c.fail("selection", "and 'selected_by' must be given together (or neither)")

    ope = data.get("ope")  # optional: only with pipeline.ope.enabled
    if ope is not None:
        ope = c.mapping(ope, "ope")
        fqe, signal = c.number(ope, "fqe", "ope."), c.string(ope, "signal", "ope.")
        ope = {**ope, "fqe": fqe, "signal": signal}

    threshold = data.get("threshold")  # optional: result files before it have none
    if threshold is not None:
        threshold = c.number(data, "threshold")
        if not 0.0 < threshold < 1.0:
            raise c.fail("threshold", f"must lie in (0, 1) or be null, got {threshold!r}")

    reward_dir = c.get(data, "reward_dir", "")
    if reward_dir is not None and not isinstance(reward_dir, str):
        raise c.fail("reward_dir", f"must be a string or null, got {reward_dir!r}")

    return RunResult(
        path=path,
        task=c.string(data, "task"),
        obs_reward=c.string(data, "obs_reward"),
        obs_policy=c.string(data, "obs_policy"),
        method=c.string(data, "method", choices=METHODS),
        agent=c.string(data, "agent", choices=AGENTS),
        supervision=_supervision(c, data),
        budget=c.integer(data, "budget"),
        seed=c.integer(data, "seed"),
        scale=c.string(data, "scale"),
        reward_quality=quality,
        reward_iterations=iterations,
        evaluations=evaluations,
        final=final,
        train_dir=c.string(data, "train_dir"),
        reward_dir=reward_dir,
        report=report,
        selected_by=selected_by,
        setting=setting,
        ope=ope,
        threshold=threshold,
    )


def one_relabelling(runs: Sequence[RunResult], relabel: str | None = None) -> list[RunResult]:
    """``runs`` with the learned rewards' runs of one relabelling only (``"R"`` or
    ``"[R>=0.5]"``, :attr:`RunResult.relabel`; default the most common among them, ties to
    the first in sorted order, so ``"R"``, the paper's), and every run whose reward is
    fixed (:data:`FIXED_REWARD_METHODS`: no threshold changes it). A comparison of methods
    (the claims, Fig. 5's correlation) reads one protocol, not a mix of two."""
    learned = sorted(r.relabel for r in runs if r.method not in FIXED_REWARD_METHODS)
    if relabel is None and learned:
        relabel = max(sorted(set(learned)), key=learned.count)
    return [r for r in runs if r.method in FIXED_REWARD_METHODS or r.relabel == relabel]


def distinct_policies(runs: Sequence[RunResult]) -> list[RunResult]:
    """``runs`` with one run per trained policy (``train_dir``), the first of each: under
    model selection one candidate picked by several metrics has a result per metric but
    one policy, which a correlation must count once."""
    seen: set[str] = set()
    out = []
    for run in runs:
        if run.train_dir not in seen:
            seen.add(run.train_dir)
            out.append(run)
    return out


def load_result(path: Path) -> RunResult:
    """Reads and validates one ``result.json``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as error:
        raise ResultError(f"{path}: cannot be read ({error})") from error
    except json.JSONDecodeError as error:
        raise ResultError(f"{path}: is not valid JSON ({error})") from error
    return parse_result(data, path)


def find_results(root: Path) -> list[Path]:
    """Every ``result.json`` under ``root`` (recursively), in a stable order.

    Raises:
        FileNotFoundError: ``root`` is not a directory.
        ResultError: no ``result.json`` under it.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a directory.")
    paths = sorted(p for p in root.rglob("result.json") if p.is_file())
    if not paths:
        raise ResultError(
            f"{root}: no result.json found under it. srl-report reads the "
            "<job dir>/<method>/result.json files that srl-pipeline writes; is this the "
            "multirun (or run) directory, and did its jobs finish?"
        )
    return paths


#: The stages of one method's folder (``srl.pipeline``), in order.
METHOD_STAGES: tuple[str, ...] = ("annotate", "reward", "relabel", "train", "ope", "evaluate")


@dataclass(frozen=True)
class Incomplete:
    """A job or method under a report's root that left no (current) ``result.json``.

    Attributes:
        path: the method's folder (``<job>/<method>``), the job's, or the sweep's.
        status: ``"failed"`` (its ``error.txt``, newer than any ``result.json``) or
            ``"missing"`` (no result and no error: killed, still running, never started).
        reason: the error's last line, or how far it got.
    """

    path: Path
    status: str
    reason: str


def _last_line(path: Path) -> str:
    lines = [line.strip() for line in path.read_text(errors="replace").splitlines() if line.strip()]
    return lines[-1] if lines else "(empty error.txt)"


def _stage_markers(method_dir: Path) -> tuple[str | None, str | None]:
    """The last stage done and the stage started but not done, in a method's folder."""
    done = [s for s in METHOD_STAGES if (method_dir / s / "done.json").is_file()]
    started = [s for s in METHOD_STAGES if (method_dir / s / "started.json").is_file()]
    return (done[-1] if done else None), (started[-1] if started else None)


def _sweep_size(sweep_dir: Path) -> int | None:
    """How many jobs Hydra's sweep in ``sweep_dir`` launches (from ``multirun.yaml``'s
    sweep overrides and ``hydra.sweeper.params``); ``None`` if it cannot tell."""
    try:
        from hydra.core.override_parser.overrides_parser import OverridesParser
        from omegaconf import OmegaConf

        cfg = OmegaConf.load(sweep_dir / "multirun.yaml")
        overrides = list(OmegaConf.select(cfg, "hydra.overrides.task") or [])
        params = OmegaConf.select(cfg, "hydra.sweeper.params") or {}
        overrides += [f"{key}={value}" for key, value in params.items()]
        size = 1
        for override in OverridesParser.create().parse_overrides(overrides):
            if override.is_sweep_override():
                size *= len(list(override.sweep_string_iterator()))
        return size
    except Exception:  # an unreadable or foreign multirun.yaml: say nothing rather than guess
        return None


def find_incomplete(root: Path) -> list[Incomplete]:
    """The methods and jobs under ``root`` that failed or left no ``result.json``.

    A method folder (one holding a stage's ``done.json``/``started.json``, or an
    ``error.txt``) without a ``result.json`` newer than its ``error.txt`` is failed or
    missing; a Hydra job folder (``.hydra/``) without any method folder is missing; a
    sweep (``multirun.yaml``) with fewer job folders than it launches misses the rest.
    """
    root = Path(root)
    if not root.is_dir():
        return []
    methods = {p.parent for p in root.rglob("error.txt")}
    for name in ("done.json", "started.json"):
        methods |= {p.parent.parent for p in root.rglob(name) if p.parent.name in METHOD_STAGES}
    # a selection's candidates train reward models only: their picks (best-<metric>) report
    methods = {m for m in methods if m.parent.name != CANDIDATES_DIR}
    out: list[Incomplete] = []
    for method in sorted(methods):
        result, error = method / "result.json", method / "error.txt"
        if error.is_file() and (
            not result.is_file() or error.stat().st_mtime >= result.stat().st_mtime
        ):
            stale = " (its result.json is from an earlier run)" if result.is_file() else ""
            out.append(Incomplete(method, "failed", _last_line(error) + stale))
        elif not result.is_file():
            done, started = _stage_markers(method)
            where = (
                f"stage {started} started, not done"
                if started
                else (f"stopped after stage {done}" if done else "no stage done")
            )
            out.append(Incomplete(method, "missing", f"no result.json ({where})"))
    jobs = sorted(p.parent for p in root.rglob(".hydra") if p.is_dir())
    for job in jobs:
        if not any(job in m.parents or m == job for m in methods) and not any(
            job.rglob("result.json")
        ):
            out.append(
                Incomplete(job, "missing", "no result.json and no error.txt: the job did not run "
                           "its stages (killed, still running, or stopped before them)")
            )  # fmt: skip
    for sweep in sorted(p.parent for p in root.rglob("multirun.yaml")):
        size = _sweep_size(sweep)
        present = sum(1 for job in jobs if job.parent == sweep)
        if size is not None and present < size:
            out.append(
                Incomplete(sweep, "missing", f"{size - present} of the sweep's {size} jobs have "
                           "no folder (not started, still queued, or lost)")
            )  # fmt: skip
    return out
