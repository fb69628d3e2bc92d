"""The ``Examples:`` of srl's docstrings run and print what they say.

Each module's doctests run as one test (``doctest.DocTestFinder`` over the module, its
own objects only), with pytest's default option ``ELLIPSIS``. Two checks keep this from
passing by running nothing: the examples found must reach a floor, and every docstring
that skips an example (``# doctest: +SKIP``) must be listed in :data:`SKIPPED` with the
reason. Skip only what costs more than a second or needs what a test run lacks.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import io
import pkgutil
import random
from pathlib import Path

import numpy as np
import pytest
import torch

import srl

MODULES = sorted(m.name for m in pkgutil.walk_packages(srl.__path__, "srl."))


def _has_examples(name: str) -> bool:
    """Whether the module's source holds a ``>>>`` prompt (read, not imported)."""
    spec = importlib.util.find_spec(name)
    return ">>> " in Path(spec.origin).read_text(encoding="utf-8")


WITH_EXAMPLES = [name for name in MODULES if _has_examples(name)]

#: Docstrings with a skipped example, and why it does not run (none today: the examples
#: that needed a dataset or an env now build a small one, each in under a second).
SKIPPED: dict[str, str] = {}

#: Floors under the counts today (44 docstrings, 161 examples): a refactor that loses
#: the examples, or a finder that stops finding them, fails here.
MIN_DOCSTRINGS = 35
MIN_EXAMPLES = 130

FLAGS = doctest.ELLIPSIS


def _doctests(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    return [t for t in doctest.DocTestFinder().find(module, name) if t.examples]


def _skips(test: doctest.DocTest) -> int:
    return sum(bool(e.options.get(doctest.SKIP)) for e in test.examples)


@pytest.fixture
def isolated_state():
    """Leaves the RNGs, torch's threads and its default dtype as the examples found them."""
    state = (torch.get_rng_state(), np.random.get_state(), random.getstate())
    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    yield
    torch.set_rng_state(state[0])
    np.random.set_state(state[1])
    random.setstate(state[2])
    torch.set_num_threads(threads)
    torch.set_default_dtype(dtype)


def run_doctests(tests: list[doctest.DocTest]) -> tuple[doctest.TestResults, str]:
    """Runs ``tests``; returns the counts and the failure report."""
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report = io.StringIO()
    for test in tests:
        runner.run(test, out=report.write)
    return runner.summarize(verbose=False), report.getvalue()


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_module_examples_pass(name, isolated_state):
    tests = _doctests(name)
    assert tests, f"{name} shows >>> prompts, yet doctest finds no example in it"
    results, report = run_doctests(tests)
    assert results.failed == 0, report


def test_examples_are_found_and_skips_are_explained():
    tests = [t for name in MODULES for t in _doctests(name)]
    assert len(tests) >= MIN_DOCSTRINGS, [t.name for t in tests]
    assert sum(len(t.examples) for t in tests) >= MIN_EXAMPLES
    skipping = {t.name for t in tests if _skips(t)}
    assert skipping == set(SKIPPED), (
        "a docstring skips an example without a reason in SKIPPED, or SKIPPED is stale: "
        f"{sorted(skipping ^ set(SKIPPED))}"
    )


def test_a_wrong_example_fails():
    parser = doctest.DocTestParser()
    wrong = parser.get_doctest(">>> 1 + 1\n3\n", {}, "wrong", "wrong.py", 0)
    results, report = run_doctests([wrong])
    assert results.failed == 1 and "Expected:\n    3\nGot:\n    2" in report
