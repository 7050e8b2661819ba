"""Metrics, tables and figures."""

from torchrl_hvac.evaluation.metrics import KPIs, kpi_table
from torchrl_hvac.evaluation.plots import plot_zone_temperatures

__all__ = ["KPIs", "kpi_table", "plot_zone_temperatures"]
