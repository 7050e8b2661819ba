"""The paper's metrics, read off the cumulative KPIs a building env reports.

* violation rate θᵢ: share of simulated minutes in which the **true** temperature of zone *i*
  is outside the comfort band, in percent;
* energy (kWh) and energy cost ($) over the period;
* discomfort in K·h (BOPTEST's thermal discomfort): the degree-minutes outside the band / 60.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from torchrl_hvac import keys


@dataclass(frozen=True)
class KPIs:
    """Episode KPIs of one building.

    Args:
        violation_rate_pct: θ per zone, in %.
        discomfort_kh: degree-hours outside the band per zone, in K·h.
        energy_kwh: electricity used.
        cost_usd: electricity cost.
        minutes: simulated minutes.
    """

    violation_rate_pct: list[float]
    discomfort_kh: list[float]
    energy_kwh: float
    cost_usd: float
    minutes: float

    @classmethod
    def from_tensordict(cls, td: TensorDictBase) -> KPIs:
        """Reads the ``("kpi", ...)`` entries of an unbatched env output.

        Examples:
            >>> from torchrl_hvac.evaluation import KPIs
            >>> from torchrl_hvac.envs import make_building
            >>> env = make_building("single_zone", period="august", seed=0)
            >>> td = env.rollout(4)  # four 15-minute steps
            >>> KPIs.from_tensordict(td[-1]["next"]).minutes
            60.0
        """
        if td.batch_dims:
            raise ValueError(
                f"KPIs.from_tensordict reads one building; got batch shape {tuple(td.batch_size)}"
            )
        minutes = float(td.get(keys.KPI_MINUTES))
        if minutes <= 0:
            raise ValueError("no simulated minutes yet: step the env before reading KPIs")
        violation = td.get(keys.KPI_VIOLATION_MINUTES).double()
        return cls(
            violation_rate_pct=(100.0 * violation / minutes).tolist(),
            discomfort_kh=(td.get(keys.KPI_VIOLATION_DEGREE_MINUTES).double() / 60.0).tolist(),
            energy_kwh=float(td.get(keys.KPI_ENERGY)),
            cost_usd=float(td.get(keys.KPI_COST)),
            minutes=minutes,
        )

    @property
    def mean_violation_rate_pct(self) -> float:
        return float(torch.tensor(self.violation_rate_pct).mean())


def kpi_table(rows: dict[str, KPIs]) -> str:
    """A plain-text table: one row per labelled run, θ per zone, energy and cost.

    Examples:
        >>> from torchrl_hvac.evaluation import KPIs, kpi_table
        >>> print(kpi_table({"onoff": KPIs([0.5, 1.0], [0.1, 0.2], 700.0, 210.0, 1440.0)}))
        run       θ zone 1 %  θ zone 2 %  energy kWh      cost $
        onoff           0.50        1.00       700.0       210.0
    """
    if not rows:
        raise ValueError("kpi_table needs at least one run")
    n = len(next(iter(rows.values())).violation_rate_pct)
    width = max(8, *(len(label) for label in rows))
    columns = [f"θ zone {i + 1} %" for i in range(n)] + ["energy kWh", "cost $"]
    lines = [" ".join([f"{'run':<{width}}"] + [f"{c:>11}" for c in columns])]
    for label, k in rows.items():
        values = [f"{v:.2f}" for v in k.violation_rate_pct]
        values += [f"{k.energy_kwh:.1f}", f"{k.cost_usd:.1f}"]
        lines.append(" ".join([f"{label:<{width}}"] + [f"{v:>11}" for v in values]))
    return "\n".join(lines)
