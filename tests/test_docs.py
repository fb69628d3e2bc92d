"""The Sphinx docs build without a warning, and the configuration reference is complete."""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

sys.path.insert(0, str(DOCS / "_ext"))
import config_reference  # noqa: E402

needs_sphinx = pytest.mark.skipif(
    not all(importlib.util.find_spec(m) for m in ("sphinx", "myst_parser", "sphinx_rtd_theme")),
    reason="sphinx, myst-parser and sphinx-rtd-theme come with the dev extra",
)


@pytest.fixture(scope="module")
def html(tmp_path_factory):
    """One warning-free HTML build (``-W``: a warning fails it), shared by the tests."""
    out = tmp_path_factory.mktemp("html")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         str(DOCS), str(out)],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    warnings = [line for line in proc.stderr.splitlines() if "WARNING" in line or "ERROR" in line]
    assert proc.returncode == 0 and not warnings, "\n".join(warnings) or proc.stderr[-3000:]
    return out


def test_reference_lists_every_field_of_every_schema():
    page = config_reference.render()
    assert {key for key, _ in config_reference.schemas()} >= {
        "task", "obs", "scale", "generate", "agent", "reward", "supervision", "train", "behaviour",
    }  # fmt: skip
    for key, cls in config_reference.schemas():
        assert f"## `{key}`" in page
        for field in dataclasses.fields(cls):
            assert f"| `{key}.{field.name}` |" in page, f"{key}.{field.name} missing"


def test_reference_lists_every_top_level_key_and_group_option():
    page = config_reference.render()
    tree = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "config.yaml"), resolve=False)
    for key in set(tree) - {"defaults", "hydra"}:
        assert f"`{key}" in page, key
    for key, _ in config_reference.schemas():
        for option in (ROOT / "conf" / key).glob("*.yaml"):
            assert f"| `{option.stem}` |" in page, f"{key}={option.stem} missing"


def test_reference_reads_defaults_and_descriptions():
    page = config_reference.render()
    assert "| `reward.t0` | int | `150` | tgr, tgr_i: the shared time (eq. 3)" in page
    assert "| `scale.episodes` | int | `1000` | dataset size |" in page  # a trailing comment
    assert "| `supervision.probability` | float or null | `null` |" in page
    assert "`episodes=6`" in page  # what scale=tiny sets


@needs_sphinx
def test_docs_build_without_warnings(html):
    for page in ("index", "quickstart", "concepts", "examples", "dataset_format", "relabel_guide",
                 "config_reference", "api"):  # fmt: skip
        assert (html / f"{page}.html").is_file(), page
    reference = (html / "config_reference.html").read_text()
    for key, cls in config_reference.schemas():
        for field in dataclasses.fields(cls):
            assert f"{key}.{field.name}<" in reference, f"{key}.{field.name} not rendered"
    assert "CRRLoss" in (html / "api.html").read_text()
    assert "\\mathbb{E}" in (html / "concepts.html").read_text()  # the equations reach MathJax
