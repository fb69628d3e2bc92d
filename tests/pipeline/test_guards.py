"""srl-pipeline refuses a data.root it cannot write, before any compute, saying what to do."""

from __future__ import annotations

import pytest

from srl.pipeline import PipelineError, run_pipeline
from tests.pipeline.conftest import make, tiny


def test_a_data_root_that_is_a_file_is_refused(tmp_path):
    root = tmp_path / "data"
    root.write_text("")
    overrides = tiny(root) + ["pipeline.methods=[sqil]"]
    with pytest.raises(PipelineError, match=rf"the dataset folder {root}/lift-features-tiny-seed0 "
                       rf"\(data.root/data.name\) cannot be written: {root} is a file, not a "
                       r"folder. Give data.root=<a writable folder>."):  # fmt: skip
        run_pipeline(make(overrides), tmp_path / "job", overrides=overrides)
    assert not (tmp_path / "job" / "sqil").exists()
