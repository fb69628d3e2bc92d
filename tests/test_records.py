"""srl.records: a run's small files copied where version control keeps them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from srl.records import MAX_RECORD_BYTES, RecordError, record_files, save_records


def _run(tmp_path):
    run = tmp_path / "runs" / "box" / "crr_gt-256x2-s0"
    (run / ".hydra").mkdir(parents=True)
    (run / "checkpoints").mkdir()
    (run / "summary.json").write_text(json.dumps({"evaluations": [{"success_rate": 0.5}]}))
    (run / "config.yaml").write_text("seed: 0\n")
    (run / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
    (run / "eval_final_50ep_seed1000.json").write_text("{}")
    (run / "final.pt").write_bytes(b"weights")
    (run / "checkpoints" / "last.pt").write_bytes(b"state")
    (run / "train.log").write_text("log\n")
    return run


def test_only_the_records_are_copied_and_an_unchanged_one_is_not_rewritten(tmp_path):
    run, dest = _run(tmp_path), tmp_path / "results" / "box" / "crr_gt-256x2-s0"
    expected = [".hydra/overrides.yaml", "config.yaml", "eval_final_50ep_seed1000.json",
                "summary.json"]  # fmt: skip
    assert [str(p) for p in record_files(run)] == expected
    assert [str(p) for p in save_records(run, dest)] == expected
    assert sorted(str(p.relative_to(dest)) for p in dest.rglob("*") if p.is_file()) == expected
    assert save_records(run, dest) == []  # nothing changed, nothing written
    assert (dest / "summary.json").stat().st_mode & 0o777 == 0o644
    (run / "summary.json").write_text("{}")
    assert [str(p) for p in save_records(run, dest)] == ["summary.json"]
    assert (dest / "summary.json").read_text() == "{}"


def test_a_stale_failure_record_goes_once_the_run_has_none(tmp_path):
    run, dest = _run(tmp_path), tmp_path / "results" / "run"
    (run / "failed.json").write_text(json.dumps({"stage": "train"}))
    save_records(run, dest)
    assert (dest / "failed.json").is_file()
    (run / "failed.json").unlink()
    (dest / "notes.md").write_text("mine")  # not a record: never touched
    save_records(run, dest)
    assert not (dest / "failed.json").exists() and (dest / "notes.md").read_text() == "mine"


def test_a_folder_without_records_and_an_oversized_record_are_refused(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RecordError, match="holds no run record"):
        save_records(empty, tmp_path / "dest")
    run = _run(tmp_path)
    (run / "eval.jsonl").write_bytes(b"x" * (MAX_RECORD_BYTES + 1))
    with pytest.raises(RecordError, match="eval.jsonl is .* bytes"):
        save_records(run, tmp_path / "dest")
    assert not (tmp_path / "dest").exists()  # nothing written


def test_a_frozen_copy_made_by_git_archive_names_its_commit(tmp_path):
    """``git archive HEAD srl`` (how a long study freezes the code it runs) fills
    ``srl/_revision.txt``; outside a checkout the records name that commit."""
    import subprocess

    from srl.records import git_revision

    root = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                          capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    archive = subprocess.run(["git", "archive", "HEAD", "srl/_revision.txt"], cwd=root,
                             capture_output=True, check=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(tmp_path)], input=archive, check=True)
    named = git_revision(tmp_path / "srl")
    assert named and (head.startswith(named) or named.startswith(head))  # abbreviations
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "_revision.txt").write_text("$Format:%h$\n")  # not substituted
    assert git_revision(tmp_path / "plain") is None  # (cached per folder: another one)
    assert git_revision(tmp_path) is None  # no file at all


def test_a_checkouts_revision_is_dirty_only_for_changes_to_the_code(tmp_path):
    """A study's frozen copy links its results/ and data/ to the main checkout's: that is
    no change to the code the records name."""
    import subprocess

    from srl.records import git_revision

    def git(*args):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
                       cwd=tmp_path, check=True, capture_output=True)  # fmt: skip

    for name in ("srl/a.py", "conf/c.yaml", "results/r.json"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x\n")
    git("init", "-q")
    git("add", ".")
    git("commit", "-qm", "c")
    (tmp_path / "results" / "r.json").unlink()  # a study's copy: results/ is a link
    (tmp_path / "results").rmdir()
    (tmp_path / "results").symlink_to(tmp_path / "srl")
    clean = git_revision(tmp_path / "srl")
    assert clean and not clean.endswith("-dirty")
    git_revision.cache_clear()
    (tmp_path / "conf" / "c.yaml").write_text("y\n")  # the configs are the code's
    assert git_revision(tmp_path / "srl") == clean + "-dirty"
    git_revision.cache_clear()
    git("checkout", "--", "conf")
    (tmp_path / "srl" / "b.py").write_text("new module\n")  # untracked code counts too
    assert git_revision(tmp_path / "srl") == clean + "-dirty"
    git_revision.cache_clear()


def test_the_lenient_reader_gives_an_object_or_none(tmp_path):
    from srl.records import read_json_object, read_records

    cases = {"ok.json": '{"a": 1}', "list.json": "[1]", "bad.json": "{not json", "empty.json": ""}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
    assert read_json_object(tmp_path / "ok.json") == {"a": 1}
    for name in ("list.json", "bad.json", "empty.json", "absent.json"):
        assert read_json_object(tmp_path / name) is None, name
    for name, text in (("a", '{"key": "x"}'), ("b", "[]"), ("c", "{")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "record.json").write_text(text)
    assert read_records(tmp_path) == [(tmp_path / "a" / "record.json", {"key": "x"})]
