"""The rolling k-minute window of (time, readings, outdoor temperature, airflow) per building.

Each row of ``("history","states")`` is built from one minute's observation by
:func:`history_row`: ``[hour_of_day, T_sensor(1..n), T_out, airflow(1..n)]`` with the airflow as
a fraction of each zone's maximum (for m = 2 levels, exactly the action). At minute ``t`` the
window ``[*B, k, 2 + 2n]`` holds minutes ``t − k … t − 1``, oldest first: as in the paper
(S_{t−i}, A_{t−i}, i ∈ [1, k]) the current reading is *not* in it, so a fault at ``t`` cannot leak
into the prediction of ``T_t``, and the raw reading and the prediction are two independent
proposals. The same functions build the offline training windows
(:func:`torchrl_hvac.trainers.data.windows`), so the predictor sees the same layout at training
and at run time.

Missing readings (NaN, from :class:`~torchrl_hvac.transforms.DropoutFault`) are replaced by the
zone's previous reading in the window (at reset, by ``fallback_c``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from torchrl_hvac import keys

DEFAULT_WINDOW_MINUTES = 20
FALLBACK_TEMPERATURE_C = 22.0


def history_row(td: TensorDictBase, max_airflow_kg_per_s: torch.Tensor) -> torch.Tensor:
    """One history row ``[N, 2 + 2n]`` per building, flat over the batch, from an observation."""
    reading = td.get(keys.SENSOR_TEMPERATURE)
    n = reading.shape[-1]
    parts = (
        td.get(keys.HOUR_OF_DAY),
        reading,
        td.get(keys.OUTDOOR_TEMPERATURE),
        td.get(keys.AIRFLOW) / max_airflow_kg_per_s,
    )
    return torch.cat([p.reshape(-1, p.shape[-1]).float() for p in parts], -1).reshape(-1, 2 + 2 * n)


def backfill(row: torch.Tensor, k: int) -> torch.Tensor:
    """A window ``[N, k, F]`` repeating ``row``, the clock running back a minute per row."""
    window = row.unsqueeze(1).repeat(1, k, 1)
    minutes_back = torch.arange(k - 1, -1, -1, dtype=row.dtype)
    window[:, :, 0] = torch.remainder(row[:, None, 0] - minutes_back / 60.0, 24.0)
    return window


def fill_missing(row: torch.Tensor, previous: torch.Tensor, n_zones: int) -> torch.Tensor:
    """Replaces NaN readings in ``row`` by those of ``previous`` (both ``[N, F]``)."""
    readings = row[:, 1 : 1 + n_zones]
    missing = readings.isnan()
    if not missing.any():
        return row
    row = row.clone()
    row[:, 1 : 1 + n_zones] = torch.where(missing, previous[:, 1 : 1 + n_zones], readings)
    return row


class SensorHistory(Transform):
    """Keeps the ``k`` minutes before the current one in ``("history","states")``.

    Place it inside the frame skip, after any :class:`~torchrl_hvac.transforms.SensorFault`, so
    that it records every minute as read. At reset the window is back-filled with the reset
    observation (the clock running backwards); partial resets refill only the buildings asked.

    Args:
        k: window length in minutes. Defaults to ``20``.

    Keyword Args:
        fallback_c: reading used when a sensor reports NaN with no earlier reading.
            Defaults to ``22.0``.

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_hvac.envs import make_building
        >>> env = TransformedEnv(make_building("four_zone", seed=0), SensorHistory(20))
        >>> env.reset()["history", "states"].shape
        torch.Size([20, 10])
    """

    def __init__(
        self, k: int = DEFAULT_WINDOW_MINUTES, *, fallback_c: float = FALLBACK_TEMPERATURE_C
    ):
        if int(k) != k or k < 1:
            raise ValueError(f"history length k must be a positive integer, got {k}")
        super().__init__(in_keys=[keys.SENSOR_TEMPERATURE], out_keys=[keys.HISTORY_STATES])
        self.k = int(k)
        self.fallback_c = float(fallback_c)
        self._states = None
        self._max_airflow = None

    def _max_airflow_kg_per_s(self) -> torch.Tensor:
        if self._max_airflow is None:
            spec = self.parent.full_observation_spec[keys.AIRFLOW]
            high = getattr(getattr(spec, "space", None), "high", None)
            if high is None:
                raise ValueError(
                    f"SensorHistory needs a bounded {keys.AIRFLOW} spec to scale the airflow, got "
                    f"{type(spec).__name__}"
                )
            self._max_airflow = high.reshape(-1, high.shape[-1])[0].clamp_min(1e-9)
        return self._max_airflow

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        row = history_row(tensordict_reset, self._max_airflow_kg_per_s())
        n = (row.shape[-1] - 2) // 2
        row = fill_missing(row, torch.full_like(row, self.fallback_c), n)
        # k + 1 rows: the k minutes before the reset minute (the output), then the reset minute.
        window = backfill(row, self.k + 1)
        mask = tensordict.get(keys.RESET, None) if tensordict is not None else None
        if mask is not None and self._states is not None and self._states.shape == window.shape:
            window = torch.where(mask.reshape(-1, 1, 1), window, self._states)
        self._states = window
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        row = history_row(next_tensordict, self._max_airflow_kg_per_s())
        n = (row.shape[-1] - 2) // 2
        row = fill_missing(row, self._states[:, -1], n)
        self._states = torch.cat([self._states[:, 1:], row.unsqueeze(1)], 1)
        return self._write(next_tensordict)

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        """Writes the k minutes before the current one (all buffered rows but the last)."""
        window = self._states[:, :-1]
        return td.set(keys.HISTORY_STATES, window.reshape(*td.batch_size, *window.shape[1:]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("SensorHistory is stateful: append it to an env, it has no offline use")

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = observation_spec[keys.SENSOR_TEMPERATURE].shape[-1]
        shape = observation_spec.shape
        observation_spec[keys.HISTORY_STATES] = Unbounded(shape=(*shape, self.k, 2 + 2 * n))
        return observation_spec
