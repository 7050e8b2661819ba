"""Metrics, tables and figures."""

from torchrl_hvac.evaluation.metrics import KPIs, kpi_table
from torchrl_hvac.evaluation.plots import plot_zone_temperatures
from torchrl_hvac.evaluation.run import (
    CONTROLLERS,
    PAPER_CONTROLLERS,
    LearnedParts,
    evaluate,
    evaluate_bound,
    fault_sensitivity,
)

__all__ = [
    "CONTROLLERS",
    "KPIs",
    "LearnedParts",
    "PAPER_CONTROLLERS",
    "evaluate",
    "evaluate_bound",
    "fault_sensitivity",
    "kpi_table",
    "plot_zone_temperatures",
]
