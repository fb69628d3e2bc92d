"""The Examples in srl.rewards' docstrings run."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["labels", "nets", "models"])
def test_docstring_examples(name):
    module = importlib.import_module(f"srl.rewards.{name}")
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
