"""The stage cache keys on the code: the same code reuses a stage, an edited source re-runs it."""

from __future__ import annotations

import json

import srl
import srl.pipeline.cache
from srl.pipeline import run_pipeline
from srl.pipeline.cache import code_version, config_hash, source_hash
from tests.pipeline.conftest import make, tiny


def test_the_source_hash_is_stable_and_changes_with_any_source(package_copies):
    package, other = package_copies
    digest = source_hash.__wrapped__  # uncached: each call reads the files
    assert digest(package) == digest(package) == digest(other)  # wherever it lives
    assert (package / "conf" / "config.yaml").is_file()  # the configs count too
    (package / "notes.txt").write_text("not code")
    assert digest(package) == digest(other)
    edited = package / "pipeline" / "cache.py"
    edited.write_text(edited.read_text() + "\n# a fix\n")
    assert digest(package) != digest(other)
    edited.write_text((other / "pipeline" / "cache.py").read_text())
    assert digest(package) == digest(other)
    conf = package / "conf" / "config.yaml"
    conf.write_text(conf.read_text().replace("gamma: 0.99", "gamma: 0.9"))
    assert digest(package) != digest(other)


def test_stage_keys_cover_the_version_and_the_sources(monkeypatch):
    before = config_hash("annotate", {"seed": 0}, "up")
    assert config_hash("annotate", {"seed": 0}, "up") == before
    monkeypatch.setattr(srl.pipeline.cache, "source_hash", lambda: "0" * 64)
    assert config_hash("annotate", {"seed": 0}, "up") != before
    monkeypatch.undo()
    monkeypatch.setattr(srl, "__version__", "9.9.9")
    assert config_hash("annotate", {"seed": 0}, "up") != before


def test_same_code_reuses_a_stage_and_edited_code_runs_it_again(data_root, tmp_path, monkeypatch):
    overrides = tiny(data_root) + ["pipeline.methods=[sqil]", "pipeline.stages=[generate,annotate]"]

    def run():
        return run_pipeline(make(overrides), tmp_path, overrides=overrides)

    assert run()["ran"] == ["sqil:annotate"]
    done = json.loads((tmp_path / "sqil" / "annotate" / "done.json").read_text())
    assert done["code"] == code_version() and done["code"]["version"] == srl.__version__
    assert run()["ran"] == []  # the same code: a hit
    monkeypatch.setattr(srl.pipeline.cache, "source_hash", lambda: "f" * 64)  # a fix landed
    assert run()["ran"] == ["sqil:annotate"]
    assert run()["ran"] == []
