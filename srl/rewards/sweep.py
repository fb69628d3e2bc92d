"""Model selection over an ``srl-reward`` sweep: every run's V scores, and the best run per metric.

The paper (Sec. 4.4) selects, per metric, the best reward model among hyperparameters (t0,
ORIL's regulariser, learning rate, batch size); each run's ``metrics.json`` holds its scores.
"""

from __future__ import annotations

import json
from pathlib import Path

from srl.metrics import Metric, RewardQuality, select_best

__all__ = ["best_run", "read_quality", "sweep_qualities"]


def read_quality(path: str | Path) -> RewardQuality:
    """V's scores in one ``srl-reward`` run's ``metrics.json`` (its ``"quality"``).

    Raises:
        ValueError: a file that is not JSON, or holds no valid ``"quality"``, naming it.
    """
    path = Path(path)
    try:
        return RewardQuality(**json.loads(path.read_text())["quality"])
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as error:
        raise ValueError(
            f"{path}: not an srl-reward metrics.json with V's scores ({error!r}); run that "
            "srl-reward job again into a fresh folder."
        ) from None


def sweep_qualities(root: str | Path) -> dict[str, RewardQuality]:
    """``{run directory relative to root: RewardQuality}`` of every ``metrics.json`` under ``root``.

    Raises:
        FileNotFoundError: when ``root`` holds no ``srl-reward`` run.
    """
    root = Path(root)
    found = {
        str(path.parent.relative_to(root)): read_quality(path)
        for path in sorted(root.rglob("metrics.json"))
    }
    if not found:
        raise FileNotFoundError(f"{root}: no srl-reward run (no metrics.json) below it.")
    return found


def best_run(root: str | Path, metric: Metric = "auc_pr") -> Path:
    """The run directory whose reward scored best on V by ``metric`` (its ``reward_model.pt``).

    Examples::

        best = best_run("multirun/reward/2026-12-12_10-00-00", "precision")
        relabel = RewardRelabel.load(best / "reward_model.pt")
    """
    return Path(root) / select_best(sweep_qualities(root), metric)
