"""Only the annotation simulator, the gt method and srl.metrics read the hidden ground truth.

A scan of every module in srl/ for the names that reach it; each file allowed to use one
says why. A new reader fails here: route it through srl.data.annotate or srl.metrics.
"""

from __future__ import annotations

import re
from pathlib import Path

SRL = Path(__file__).resolve().parents[2] / "srl"
TOKENS = ("gt_success", "gt_solved", "with_ground_truth", "HIDDEN_KEYS", "GT_KEY",
          "ground_truth_dataset", "row_labels", "GroundTruthReward")  # fmt: skip
PATTERN = re.compile(r"\b(" + "|".join(TOKENS) + r")\b")

#: file -> (tokens it may use, why).
ALLOWED = {
    "data/schema.py": (TOKENS, "declares the hidden keys"),
    "data/writer.py": (TOKENS, "writes the env's success as gt_success"),
    "data/dataset.py": (TOKENS, "hides the keys unless with_ground_truth=True"),
    "data/__init__.py": (("HIDDEN_KEYS",), "re-exports schema.HIDDEN_KEYS"),
    "data/annotate.py": (TOKENS, "the annotation simulator"),
    "data/info.py": (TOKENS, "srl-dataset-info's statistics and montage (docs/datasets.md)"),
    "cli/dataset_info.py": (TOKENS, "srl-dataset-info"),
    "rewards/ground_truth.py": (TOKENS, "the gt method's model and labels"),
    "rewards/methods.py": (
        ("row_labels", "GroundTruthReward"),
        "GroundTruthMethod (gt) and DemoGroundTruthMethod (gt_demos: D_E's true step labels)",
    ),
    "rewards/relabel.py": (
        ("ground_truth_dataset", "GroundTruthReward", "GT_KEY"),
        "relabelling with the gt model (and whether a dataset's reward already is it)",
    ),
    "rewards/__init__.py": (("GroundTruthReward",), "re-exports the gt model"),
}


def test_only_the_allowed_modules_read_the_ground_truth():
    offenders = []
    for path in sorted(SRL.rglob("*.py")):
        rel = path.relative_to(SRL).as_posix()
        if rel.startswith("metrics/"):
            continue  # the metrics may read it
        found = set(PATTERN.findall(path.read_text()))
        allowed = set(ALLOWED.get(rel, ((), ""))[0])
        if found - allowed:
            offenders.append(f"srl/{rel}: {sorted(found - allowed)}")
    assert not offenders, (
        "only srl.data.annotate, the gt method and srl.metrics may read the hidden ground "
        "truth; found in: " + "; ".join(offenders)
    )


def test_the_scan_finds_a_reader():
    # The scan itself must be able to fail: it sees the simulator's own reads.
    assert PATTERN.findall((SRL / "data" / "annotate.py").read_text())
    assert not PATTERN.findall("reward = td['next', 'reward']")
