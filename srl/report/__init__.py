"""``srl-report``: a multirun's ``result.json`` files into a table (mean, 95% CI over seeds)
and the paper's figures (curves, reward metric against return, TGR-i over iterations); and
``srl-reward`` runs' ``metrics.json`` into a table of reward quality on V; and the capacity
study's run folders into its table.
"""

from srl.report.build import build_report, claims_page, load_runs
from srl.report.capacity import CapacityTable, capacity_table, write_capacity_report
from srl.report.results import (
    Incomplete,
    ResultError,
    RunResult,
    find_incomplete,
    find_results,
    load_result,
    parse_result,
)
from srl.report.rewards import (
    RewardTable,
    collect_reward_runs,
    reward_label,
    reward_table,
)
from srl.report.stats import Interval, mean_ci, student_t_quantile
from srl.report.table import Row, group_runs

__all__ = [
    "CapacityTable",
    "Incomplete",
    "Interval",
    "ResultError",
    "Row",
    "RewardTable",
    "RunResult",
    "build_report",
    "capacity_table",
    "claims_page",
    "collect_reward_runs",
    "find_incomplete",
    "find_results",
    "group_runs",
    "load_result",
    "load_runs",
    "mean_ci",
    "parse_result",
    "reward_label",
    "reward_table",
    "student_t_quantile",
    "write_capacity_report",
]
