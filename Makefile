# srl — developer tasks.  `make setup`, `make run ARGS="..."`, `make test`.
# `make run` is srl-pipeline's built-in default (experiment=quickstart; docs/pipeline.md).
PYTHON ?= python
MUJOCO_GL ?= egl
export PYTHON MUJOCO_GL

ARGS ?=
PYTEST_ARGS ?=
# pytest-xdist: the suite's files spread over this many worker processes (one per core of
# the 2-core CI machine); TEST_WORKERS=0 runs it in one process.
TEST_WORKERS ?= 2
LINT_DIRS := $(wildcard srl tests examples benchmarks scripts studies)
BENCHMARKS := $(wildcard benchmarks/*.py)

.PHONY: setup run demo lint test test-all bench docs clean

setup:
	bash scripts/setup.sh

run: setup
	$(PYTHON) -m srl.cli.pipeline $(ARGS)

# The scripted expert on one task and a PNG strip of its cameras (srl-demo).
demo: setup
	$(PYTHON) -m srl.cli.demo $(ARGS)

lint: setup
	$(PYTHON) -m ruff check $(LINT_DIRS)

# pytest exits 5 when it collects no test: make treats that as a failure, on purpose.
test: setup
	$(PYTHON) -m ruff check $(LINT_DIRS)
	$(PYTHON) -m pytest -m "not slow" -n $(TEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

test-all: setup
	$(PYTHON) -m ruff check $(LINT_DIRS)
	$(PYTHON) -m pytest -n $(TEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

# The benchmarks compare against d3rlpy: the bench extra installs it.
bench: setup
	@$(PYTHON) -c "import d3rlpy" 2>/dev/null || $(PYTHON) -m pip install -q -e ".[bench]"
	@if [ -z "$(BENCHMARKS)" ]; then echo "bench: no benchmarks/*.py"; exit 1; fi
	@set -e; for f in $(BENCHMARKS); do echo "== $$f"; $(PYTHON) $$f; done

docs: setup
	@$(PYTHON) -c "import sphinx, myst_parser, sphinx_rtd_theme" 2>/dev/null || $(PYTHON) -m pip install -q -e ".[docs]"
	$(PYTHON) -m sphinx -W --keep-going -b html docs docs/_build/html

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache docs/_build .make
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
