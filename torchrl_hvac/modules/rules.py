"""Rule-based policies: the ON-OFF thermostat (baseline and data collector), the pre-cooling
schedule and fixed levels."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_hvac import keys
from torchrl_hvac.configs import RuleConfig
from torchrl_hvac.envs.building import deadband_on


class _Deadband(nn.Module):
    def __init__(self, on_above_c: float, off_below_c: float, top_level: int):
        super().__init__()
        self.register_buffer("on_above_c", torch.tensor(float(on_above_c)))
        self.register_buffer("off_below_c", torch.tensor(float(off_below_c)))
        self.top_level = top_level

    def forward(self, temperature: torch.Tensor, airflow: torch.Tensor) -> torch.Tensor:
        on = deadband_on(temperature, airflow > 0, self.on_above_c, self.off_below_c)
        return on.long() * self.top_level


class OnOffController(TensorDictModule):
    """Cooling thermostat per zone: full airflow above ``on_above``, off below ``off_below``.

    Between the two thresholds each zone keeps what it did last minute, which it reads from
    ``("hvac","airflow")``, so the policy itself is stateless and works at any batch size. It
    reads ``("sensor","zone_temperature")`` (or ``in_key``) and writes ``"action"``.

    Args:
        n_zones: number of zones (checked against the input's last dimension).

    Keyword Args:
        on_above: switch cooling on above this temperature, °C. Defaults to ``23.0``.
        off_below: switch cooling off below this temperature, °C. Defaults to ``21.0``.
        levels: number of airflow levels; "on" is the highest. Defaults to ``2``.
        in_key: the temperature it reads. Defaults to ``("sensor","zone_temperature")``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.modules import OnOffController
        >>> from tensordict import TensorDict
        >>> policy = OnOffController(2)
        >>> td = TensorDict({("sensor", "zone_temperature"): torch.tensor([[25.0, 22.0]]),
        ...                  ("hvac", "airflow"): torch.tensor([[0.0, 0.0]])}, [1])
        >>> policy(td)["action"]
        tensor([[1, 0]])
    """

    def __init__(
        self,
        n_zones: int,
        *,
        on_above: float = 23.0,
        off_below: float = 21.0,
        levels: int = 2,
        in_key: tuple[str, str] = keys.SENSOR_TEMPERATURE,
    ):
        if not off_below < on_above:
            raise ValueError(
                f"OnOffController needs off_below < on_above, got off_below={off_below}, "
                f"on_above={on_above}"
            )
        if levels < 2:
            raise ValueError(f"OnOffController needs levels >= 2, got {levels}")
        super().__init__(
            _Deadband(on_above, off_below, levels - 1),
            in_keys=[in_key, keys.AIRFLOW],
            out_keys=[keys.ACTION],
        )
        self.n_zones = n_zones


class _Schedule(nn.Module):
    def __init__(self, config: RuleConfig, top_level: int):
        super().__init__()
        self.day = _Deadband(config.on_above_c, config.off_below_c, top_level)
        self.precool = _Deadband(config.precool_on_above_c, config.precool_off_below_c, top_level)
        self.hours = config.precool_hours
        self.last_day = 6 if config.precool_weekends else 4

    def forward(self, temperature, airflow, hour, day_of_week) -> torch.Tensor:
        start, end = self.hours
        window = (hour >= start) & (hour < end) & (day_of_week <= self.last_day)
        normal = self.day(temperature, airflow)
        return torch.where(window, self.precool(temperature, airflow), normal)


class PrecoolController(TensorDictModule):
    """The band-edge thermostat with a weekday pre-cooling window (:class:`RuleConfig`).

    Outside the window it is an :class:`OnOffController` at ``on_above_c`` / ``off_below_c``;
    inside it, the same deadband at the ``precool_*`` temperatures, so the zones and their
    mass are cold when the afternoon peak starts. It reads the temperature, the airflow,
    ``("time","hour_of_day")`` and ``("time","day_of_week")`` (the hour of the minute just
    simulated) and writes ``"action"``.

    Args:
        n_zones: number of zones.

    Keyword Args:
        config: the thresholds and the window. Defaults to :class:`RuleConfig` ``()``.
        levels: number of airflow levels; "on" is the highest. Defaults to ``2``.
        in_key: the temperature it reads. Defaults to ``("sensor","zone_temperature")``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.modules import PrecoolController
        >>> from tensordict import TensorDict
        >>> td = TensorDict({("sensor", "zone_temperature"): torch.tensor([[21.0], [21.0]]),
        ...                  ("hvac", "airflow"): torch.zeros(2, 1),
        ...                  ("time", "hour_of_day"): torch.tensor([[7.0], [15.0]]),
        ...                  ("time", "day_of_week"): torch.tensor([[2.0], [2.0]])}, [2])
        >>> PrecoolController(1)(td)["action"]  # 07:00 pre-cools, 15:00 lets 21 °C be
        tensor([[1],
                [0]])
    """

    def __init__(
        self,
        n_zones: int,
        *,
        config: RuleConfig | None = None,
        levels: int = 2,
        in_key: tuple[str, str] = keys.SENSOR_TEMPERATURE,
    ):
        if levels < 2:
            raise ValueError(f"PrecoolController needs levels >= 2, got {levels}")
        config = config if config is not None else RuleConfig()
        super().__init__(
            _Schedule(config, levels - 1),
            in_keys=[in_key, keys.AIRFLOW, keys.HOUR_OF_DAY, keys.DAY_OF_WEEK],
            out_keys=[keys.ACTION],
        )
        self.n_zones, self.config = n_zones, config


class _Constant(nn.Module):
    def __init__(self, level: int):
        super().__init__()
        self.level = level

    def forward(self, airflow: torch.Tensor) -> torch.Tensor:
        return torch.full(airflow.shape, self.level, dtype=torch.int64)


class ConstantController(TensorDictModule):
    """Every zone at one fixed airflow level: free-floating (``0``) or full cooling.

    It reads ``("hvac","airflow")`` only for its shape and writes ``"action"``.

    Args:
        level: the airflow level of every zone.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.modules import ConstantController
        >>> from tensordict import TensorDict
        >>> td = TensorDict({("hvac", "airflow"): torch.zeros(3, 4)}, [3])
        >>> ConstantController(1)(td)["action"].sum().item()
        12
    """

    def __init__(self, level: int):
        if level < 0:
            raise ValueError(f"ConstantController level must be >= 0, got {level}")
        super().__init__(_Constant(int(level)), in_keys=[keys.AIRFLOW], out_keys=[keys.ACTION])


class _RandomHold(nn.Module):
    def __init__(self, levels: int, hold_minutes: tuple[int, int], seed: int):
        super().__init__()
        self.levels, self.hold_minutes = levels, hold_minutes
        self.generator = torch.Generator().manual_seed(seed)
        self.level, self.left = None, None

    def forward(self, airflow: torch.Tensor) -> torch.Tensor:
        if self.level is None or self.level.shape != airflow.shape:
            self.level = torch.zeros(airflow.shape, dtype=torch.int64)
            self.left = torch.zeros(airflow.shape, dtype=torch.int64)
        redraw = self.left <= 0
        if redraw.any():
            shape = airflow.shape
            level = torch.randint(0, self.levels, shape, generator=self.generator)
            low, high = self.hold_minutes
            hold = torch.randint(low, high + 1, shape, generator=self.generator)
            self.level = torch.where(redraw, level, self.level)
            self.left = torch.where(redraw, hold, self.left)
        self.left = self.left - 1
        return self.level.clone()


class RandomAirflowController(TensorDictModule):
    """Exploratory data collection: each zone holds a random airflow level for a random
    number of minutes, then draws again — states no thermostat visits (long cooling below
    the band, long drifts above it), so a predictor trained on them has seen the airflow act.

    Call it once per simulated minute (a per-minute env); it keeps its draws itself, from its
    own seeded generator. It reads ``("hvac","airflow")`` for the shape and writes
    ``"action"``.

    Keyword Args:
        levels: number of airflow levels, 0 (off) to ``levels - 1``. Defaults to ``2``.
        hold_minutes: ``(fewest, most)`` minutes a level is held. Defaults to ``(5, 60)``.
        seed: seeds the draws. Defaults to ``0``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.modules import RandomAirflowController
        >>> from tensordict import TensorDict
        >>> policy = RandomAirflowController(hold_minutes=(3, 3))
        >>> td = TensorDict({("hvac", "airflow"): torch.zeros(1, 2)}, [1])
        >>> actions = [policy(td)["action"].clone() for _ in range(6)]
        >>> all(torch.equal(actions[0], a) for a in actions[:3])  # held 3 minutes
        True
    """

    def __init__(self, *, levels: int = 2, hold_minutes: tuple[int, int] = (5, 60), seed: int = 0):
        low, high = (int(v) for v in hold_minutes)
        if levels < 2 or not 1 <= low <= high:
            raise ValueError(
                f"RandomAirflowController needs levels >= 2 and 1 <= fewest <= most hold "
                f"minutes, got levels={levels}, hold_minutes={hold_minutes}"
            )
        super().__init__(
            _RandomHold(levels, (low, high), seed), in_keys=[keys.AIRFLOW], out_keys=[keys.ACTION]
        )
