"""Sphinx configuration of srl's documentation (``make docs``; CI builds it with ``-W``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))
os.environ.setdefault("MUJOCO_GL", "egl")

import srl  # noqa: E402

project = "srl"
author = "the srl authors"
copyright = "2026, the srl authors"
release = version = srl.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "config_reference",
    "srl_autodoc",
    "inventories",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# The API reference (docs/api.md): srl's own members, with their own docstrings only;
# docs/_ext/srl_autodoc.py restores the constructor signatures TorchRL's wrappers hide.
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_inherit_docstrings = False
autodoc_member_order = "bysource"

# Links to PyTorch, TorchRL and tensordict: docs/_ext/inventories.py writes their
# objects.inv offline (the build has no network) and sets intersphinx_mapping to them.
intersphinx_mapping: dict[str, tuple[str, str]] = {}

html_theme = "sphinx_rtd_theme"
html_static_path = ["_static"]
