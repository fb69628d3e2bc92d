"""``srl-report``: a multirun's ``result.json`` files into a table (mean, 95% CI over seeds)
and the paper's figures (curves, reward metric against return, TGR-i over iterations).
"""

from srl.report.build import build_report, load_runs
from srl.report.results import ResultError, RunResult, find_results, load_result, parse_result
from srl.report.stats import Interval, mean_ci, student_t_quantile
from srl.report.table import Row, group_runs

__all__ = [
    "Interval",
    "ResultError",
    "Row",
    "RunResult",
    "build_report",
    "find_results",
    "group_runs",
    "load_result",
    "load_runs",
    "mean_ci",
    "parse_result",
    "student_t_quantile",
]
