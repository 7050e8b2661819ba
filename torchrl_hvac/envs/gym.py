"""A thin gymnasium adapter over an unbatched :class:`~torchrl_hvac.envs.BuildingEnv`.

Registered ids (:mod:`torchrl_hvac.gym_ids`): ``torchrl_hvac/SingleZone-v0`` and
``torchrl_hvac/FourZone-v0``. The
observation is a flat float32 vector, the action a ``MultiDiscrete`` airflow level per zone.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from tensordict import TensorDict

from torchrl_hvac import keys
from torchrl_hvac.envs.factory import make_building
from torchrl_hvac.gym_ids import GYM_IDS, register_gym_envs  # noqa: F401  (re-exported)

#: The observation vector, in order, with the physical bounds of each entry.
OBSERVATION_KEYS = {
    keys.HOUR_OF_DAY: (0.0, 24.0),
    keys.DAY_OF_WEEK: (0.0, 6.0),
    keys.SENSOR_TEMPERATURE: (-100.0, 100.0),
    keys.OUTDOOR_TEMPERATURE: (-100.0, 100.0),
    keys.SOLAR_IRRADIANCE: (0.0, 2000.0),
    keys.FORECAST_OUTDOOR_TEMPERATURE: (-100.0, 100.0),
    keys.FORECAST_SOLAR_IRRADIANCE: (0.0, 2000.0),
    keys.PRICE: (0.0, 100.0),
}


class GymBuildingEnv(gymnasium.Env):
    """A building as a ``gymnasium.Env`` (one control step of ``step_minutes`` per step).

    The observation concatenates :data:`OBSERVATION_KEYS` (NaN readings from a dropout fault
    fall outside the Box): hour of day, day of week, the ``n``
    sensor readings, outdoor temperature, solar irradiance, the ``h``-step forecasts of both,
    and the price. The reward is the env's; ``truncated`` is set at the end of the period and
    ``terminated`` never is. ``info`` carries the KPIs and the true zone temperatures.

    Args:
        preset: a building preset. Defaults to ``"four_zone"``.

    Keyword Args:
        **kwargs: passed to :func:`~torchrl_hvac.envs.make_building` (``period``, ``weather``,
            overrides); ``batch_size`` must stay unbatched.

    Examples:
        >>> import gymnasium
        >>> env = gymnasium.make("torchrl_hvac/SingleZone-v0", period="august")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape
        (12,)
    """

    metadata = {"render_modes": []}

    def __init__(self, preset: str = "four_zone", **kwargs: Any):
        if kwargs.get("batch_size", ()) not in ((), torch.Size()):
            raise ValueError(
                f"the gymnasium adapter is unbatched, got batch_size={kwargs['batch_size']}"
            )
        self.env = make_building(preset, **kwargs)
        n, m = self.env.n_zones, self.env.config.action_levels
        widths = [self.env.observation_spec[key].shape[-1] for key in OBSERVATION_KEYS]
        bounds = list(OBSERVATION_KEYS.values())
        low = np.concatenate([np.full(w, lo) for w, (lo, _) in zip(widths, bounds, strict=True)])
        high = np.concatenate([np.full(w, hi) for w, (_, hi) in zip(widths, bounds, strict=True)])
        self.observation_space = gymnasium.spaces.Box(
            low.astype(np.float32), high.astype(np.float32), dtype=np.float32
        )
        self.action_space = gymnasium.spaces.MultiDiscrete([m] * n)
        self._td = None

    def _flatten(self, td: TensorDict) -> np.ndarray:
        return torch.cat([td[key].float() for key in OBSERVATION_KEYS], -1).numpy()

    @staticmethod
    def _info(td: TensorDict) -> dict[str, Any]:
        info = {"_".join(key): td[key].numpy() for key in keys.KPI_KEYS}
        info["true_zone_temperature"] = td[keys.TRUE_TEMPERATURE].numpy()
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(seed)
        self._td = self.env.reset()
        return self._flatten(self._td), self._info(self._td)

    def step(self, action):
        """One env step (``step_minutes`` simulated minutes) under ``action`` (an airflow level
        per zone).

        Returns:
            ``(observation, reward, terminated, truncated, info)``, gymnasium's five-tuple.
        """
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        action = torch.as_tensor(np.asarray(action), dtype=torch.int64).reshape(-1)
        if action.shape != (self.env.n_zones,):
            raise ValueError(
                f"action must hold {self.env.n_zones} airflow levels, "
                f"got shape {tuple(action.shape)}"
            )
        self._td.set(keys.ACTION, action)
        out = self.env.step(self._td)["next"]
        self._td = out
        return (
            self._flatten(out),
            float(out[keys.REWARD]),
            bool(out[keys.TERMINATED]),
            bool(out[keys.TRUNCATED]),
            self._info(out),
        )
