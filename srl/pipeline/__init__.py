"""``srl-pipeline``'s stages: generate, annotate, learn the reward, relabel, train, evaluate, report.

It sits on the composition floor beside :mod:`srl.jobs`: each stage runs one of its jobs
and is cached by the hash of the configuration that decides its output.
"""

from __future__ import annotations

from srl.config.pipeline import METHODS, STAGES, PipelineConfig, job_methods
from srl.pipeline.run import PipelineError, run_pipeline

__all__ = [
    "METHODS",
    "STAGES",
    "PipelineConfig",
    "PipelineError",
    "job_methods",
    "run_pipeline",
]
