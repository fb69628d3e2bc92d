"""Policy evaluation in the env: success rate and return over N episodes (the paper's score)."""

from srl.evaluation.evaluate import EvalResult, evaluate

__all__ = ["EvalResult", "evaluate"]
