"""``srl-pipeline``'s stages: generate, annotate, learn the reward, relabel, train, evaluate, report.

It sits at the ``cli`` floor: it composes the same functions as ``srl-generate``,
``srl-reward``, ``srl-train`` and ``srl-report`` (:mod:`srl.cli`), caching each stage.
"""

from __future__ import annotations

from srl.pipeline.config import METHODS, STAGES, PipelineConfig, job_methods

__all__ = [
    "METHODS",
    "STAGES",
    "PipelineConfig",
    "PipelineError",
    "job_methods",
    "run_pipeline",
]


def __getattr__(name: str):
    # The runner imports the cli modules (which import srl.config, which imports
    # srl.pipeline.config): loaded on first use, not when srl.config loads this package.
    if name in ("run_pipeline", "PipelineError"):
        from srl.pipeline import run

        return getattr(run, name)
    raise AttributeError(f"module 'srl.pipeline' has no attribute {name!r}")
