"""How much the simulated annotators give on each dataset, against the paper's counts.

``srl-report --annotations DATASET... --scale cpu --seeds 0 1 2`` runs
:func:`srl.data.annotate` with the scale's supervision settings (``supervision=episode`` and
``supervision=timestep`` composed with ``scale=<scale>``, budget 1x) at each seed and tables
what it drew: D, D_E, D_0, V and D_U per task and seed, beside the paper's counts (its
Sec. 4.1 and 4.3). Reads the hidden ground truth, as the annotators do; writes nothing but
the table.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from srl.data.annotate import AnnotationError, annotate
from srl.data.dataset import TrajectoryDataset

__all__ = ["PAPER_COUNTS", "AnnotationCounts", "annotation_counts", "annotation_table"]

#: The paper's annotated episodes per task: episode-level D_E, timestep-level D_0 and the
#: validation set V (Konyushkova et al. 2020, Sec. 4.1 and 4.3), from a D of about 4000.
PAPER_COUNTS = {
    "box": {"demos": 181, "timestep_demos": 28, "validation": 89},
    "insertion": {"demos": 199, "timestep_demos": 16, "validation": 101},
    "slide": {"demos": 206, "timestep_demos": 19, "validation": 76},
    "stack_banana": {"demos": 371, "timestep_demos": 47, "validation": 59},
}


@dataclasses.dataclass
class AnnotationCounts:
    """What one seed's annotators drew on one dataset (``None``: that draw failed, ``error``
    says why)."""

    dataset: str
    task: str
    seed: int
    episode: dict | None  # annotate(..., supervision="episode").counts
    timestep: dict | None
    probabilities: dict  # supervision kind -> the effective draw probability (budget 1x)
    error: str = ""


def _settings(scale: str) -> dict[str, dict]:
    """``annotate``'s keyword arguments per supervision kind, as ``scale`` composes them."""
    from srl.config import CONF_DIR, compose, validate

    scales = sorted(f.stem for f in (Path(CONF_DIR) / "scale").glob("*.yaml"))
    if scale not in scales:
        raise ValueError(f"no scale {scale!r}; choose one of: {', '.join(scales)}.")
    out = {}
    for kind in ("episode", "timestep"):
        cfg = compose([f"scale={scale}", f"supervision={kind}"])
        out[kind] = validate(cfg)["supervision"].kwargs()
    return out


def annotation_counts(
    datasets: list[Path], *, scale: str = "cpu", seeds: tuple[int, ...] = (0, 1, 2)
) -> list[AnnotationCounts]:
    """The annotators' draws on each dataset and seed with ``scale``'s settings.

    Raises:
        ValueError: an unknown ``scale``.
        DatasetError: a dataset that is missing, damaged or not srl's (its message names
            the folder).
    """
    settings = _settings(scale)
    rows = []
    for path in datasets:
        dataset = TrajectoryDataset(path)
        task = dataset.manifest.task
        for seed in seeds:
            counts, errors = {}, []
            for kind, kwargs in settings.items():
                try:
                    counts[kind] = annotate(dataset, seed=seed, **kwargs).counts
                except AnnotationError as error:
                    counts[kind] = None
                    errors.append(f"{kind}: {error}")
            probabilities = {
                kind: min(1.0, kwargs["budget"] * kwargs["probability"])
                for kind, kwargs in settings.items()
            }
            rows.append(
                AnnotationCounts(
                    str(path),
                    task,
                    seed,
                    counts["episode"],
                    counts["timestep"],
                    probabilities,
                    "; ".join(errors),
                )  # fmt: skip
            )
    return rows


def _cell(counts: dict | None, key: str) -> str:
    return "failed" if counts is None else str(counts[key])


def annotation_table(rows: list[AnnotationCounts], *, scale: str) -> str:
    """A markdown table of ``rows`` with the paper's counts beside each task."""
    if not rows:
        raise ValueError("no dataset to table")
    p = rows[0].probabilities
    lines = [
        f"Annotations at `scale={scale}` (budget 1x): D_E drawn with p = {p['episode']:.4g}, "
        f"D_0 with p = {p['timestep']:.4g}; the paper's from a D of about 4000 episodes.",
        "",
        "| task | seed | D (successful) | D_E (episode level) | D_0 (timestep level) | "
        "V: episodes (successful), positive steps | D_U (successful) | paper: D_E / D_0 / V |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        ep, ts = row.episode, row.timestep
        base = ep or ts
        paper = PAPER_COUNTS.get(row.task)
        paper_cell = (
            f"{paper['demos']} / {paper['timestep_demos']} / {paper['validation']}"
            if paper
            else "–"
        )
        if base is None:
            d = v = "failed"
        else:
            d = f"{base['reward']} ({base['reward_successful']})"
            v = (
                f"{base['validation']} ({base['validation_successful']}), "
                f"{base['validation_positive_steps']} of {base['validation_steps']}"
            )
        unlabelled = (
            "failed" if ep is None else f"{ep['unlabelled']} ({ep['unlabelled_successful']})"
        )
        lines.append(
            f"| {row.task} | {row.seed} | {d} | {_cell(ep, 'demos')} | {_cell(ts, 'demos')} | "
            f"{v} | {unlabelled} | {paper_cell} |"
        )
    failed = [row for row in rows if row.error]
    if failed:
        lines += ["", "Failed draws:"] + [
            f"- {row.task}, seed {row.seed}: {row.error}" for row in failed
        ]
    return "\n".join(lines) + "\n"
