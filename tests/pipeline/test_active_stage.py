"""The annotate stage with ``supervision=active``: what it hashes, what it writes, how a
result names it."""

from __future__ import annotations

import json
from types import SimpleNamespace

from srl.config import compose, validate
from srl.data.annotate import ACTIVE_KEYS, MIX_KEYS, Annotations
from srl.pipeline.stages import AnnotateStage, Job, MethodRun
from tests.rewards.toy import write_toy_dataset

PAPER_KEYS = {"kind", "budget", "probability", "reward_fraction", "validation_fraction"}


def stage_config(overrides):
    return AnnotateStage().config(SimpleNamespace(cfg=compose(["obs=features", *overrides])))


def test_the_paper_kinds_hash_what_they_hashed_before_active():
    for kind in ("episode", "timestep"):
        assert set(stage_config([f"supervision={kind}"])["supervision"]) == PAPER_KEYS
    active = set(stage_config(["supervision=active"])["supervision"])
    assert active == PAPER_KEYS | set(ACTIVE_KEYS) and not active & set(MIX_KEYS)
    chosen = stage_config(["supervision=active", "supervision.chooser=random"])
    assert chosen != stage_config(["supervision=active"])  # the chooser decides the output


def test_the_stage_writes_active_annotations_and_their_rounds(tmp_path):
    toy = write_toy_dataset(
        tmp_path / "toy", [(10, 6) if i % 2 == 0 else (10, None) for i in range(48)]
    )
    cfg = compose([
        "obs=features", "supervision=active", "supervision.episodes=6", "supervision.rounds=2",
        "supervision.ensemble=2", "supervision.member_steps=10", "supervision.member_batch=16",
        "supervision.member_t0=5", "supervision.reward_fraction=0.75",
        "supervision.validation_fraction=0.1", "seed=0",
    ])  # fmt: skip
    run = MethodRun("tgr", cfg, tmp_path / "job" / "tgr", Job(cfg, tmp_path / "job", toy))
    (run.stage_dir("annotate")).mkdir(parents=True)
    done = AnnotateStage().run(run)
    rounds = json.loads((run.stage_dir("annotate") / "rounds.json").read_text())
    assert [len(r["shown"]) for r in rounds] == [3, 3] and done["counts"]["annotated"] == 6
    saved = Annotations.load(AnnotateStage.annotations(run), toy)
    shown = {i for r in rounds for i in r["shown"]}
    assert set(saved.demos.tolist()) <= shown and saved.supervision == "episode"
    assert validate(cfg)["supervision"].result_tag() == ("active_disagreement", 6)
