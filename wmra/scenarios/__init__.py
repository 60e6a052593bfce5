"""The dissertation's experiments as data, one shared runner, logs and metrics."""

from .build import Setup, build, scenario_robot
from .config import Gains, Scenario, SegmentSpec, SineSpec
from .library import SCENARIOS, get_scenario, scenario_names
from .log import LogError, LogWriter, RunLog
from .metrics import METRIC_KEYS, compute_metrics, count_reversals, metrics_table
from .runner import RunResult, log_fields, run
from .why import CAUSES, level_cause, why_not_met

__all__ = [
    "CAUSES",
    "METRIC_KEYS",
    "SCENARIOS",
    "Gains",
    "LogError",
    "LogWriter",
    "RunLog",
    "RunResult",
    "Scenario",
    "SegmentSpec",
    "Setup",
    "SineSpec",
    "build",
    "compute_metrics",
    "count_reversals",
    "get_scenario",
    "level_cause",
    "log_fields",
    "metrics_table",
    "run",
    "scenario_names",
    "scenario_robot",
    "why_not_met",
]
