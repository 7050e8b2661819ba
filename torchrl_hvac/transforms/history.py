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

On a block-stepped building (one step = T minutes) the rows come from the step's per-minute
series ``("minutes", ...)``, so the window is the same for any T and any k (k < T, k = T,
k > T): the k minutes before the step's last minute.

Missing readings (NaN, from :class:`~torchrl_hvac.transforms.DropoutFault`) are replaced by the
zone's previous reading in the window (at reset, by ``fallback_c``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform
from torchrl.envs.transforms.utils import _get_reset

from torchrl_hvac import keys

DEFAULT_WINDOW_MINUTES = 20
FALLBACK_TEMPERATURE_C = 22.0


HISTORY_KEYS = (keys.HOUR_OF_DAY, keys.SENSOR_TEMPERATURE, keys.OUTDOOR_TEMPERATURE, keys.AIRFLOW)


def max_airflow_of(spec) -> torch.Tensor:
    """The maximum airflow ``[*B, n]`` of a bounded ``("hvac","airflow")`` spec, which the
    history scales the airflow by; a clear error for an unbounded one."""
    high = getattr(getattr(spec, "space", None), "high", None)
    if high is None or not bool(torch.isfinite(high).all()) or bool((high > 1e6).any()):
        raise ValueError(
            f"the history scales the airflow by its maximum and needs a bounded {keys.AIRFLOW} "
            f"spec (Bounded, high = the zone's maximum airflow in kg/s), got "
            f"{type(spec).__name__}"
            + ("" if high is None else f" with high {high.reshape(-1)[:4].tolist()}")
        )
    return high


def history_row(td: TensorDictBase, max_airflow_kg_per_s: torch.Tensor) -> torch.Tensor:
    """One history row ``[N, 2 + 2n]`` per building, flat over the batch, from an observation."""
    return history_rows(td, max_airflow_kg_per_s, series=False)[:, 0]


def history_rows(
    td: TensorDictBase,
    max_airflow_kg_per_s: torch.Tensor,
    *,
    series: bool = True,
    owner: object = "SensorHistory",
) -> torch.Tensor:
    """History rows ``[N, T, 2 + 2n]`` of a step's minutes (``series``) or ``[N, 1, 2 + 2n]``
    of its top-level keys, flat over the batch."""
    parts = []
    for key in HISTORY_KEYS:
        name = keys.minute_series(key) if series else key
        parts.append(keys.require(td, name, owner))
    reading = parts[1]
    n = reading.shape[-1]
    rows = reading.shape[-2] if series else 1
    parts[3] = parts[3] / max_airflow_kg_per_s
    return torch.cat([p.reshape(-1, rows, p.shape[-1]).float() for p in parts], -1).reshape(
        -1, rows, 2 + 2 * n
    )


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


class _ScalesAirflow:
    """For transforms that build history rows: the zones' maximum airflow ``[n]``, read once
    from the parent env's bounded spec (the transform registers ``_max_airflow``)."""

    def _max_airflow_kg_per_s(self) -> torch.Tensor:
        if self._max_airflow is None:
            high = max_airflow_of(self.parent.full_observation_spec[keys.AIRFLOW])
            self._max_airflow = high.reshape(-1, high.shape[-1])[0].clamp_min(1e-9)
        return self._max_airflow


class SensorHistory(_ScalesAirflow, Transform):
    """Keeps the ``k`` minutes before the current one in ``("history","states")``.

    Place it after any :class:`~torchrl_hvac.transforms.SensorFault`, so that it records every
    minute as read: each step appends the step's ``("minutes", ...)`` rows (or, on an env
    without them, its top-level keys as one minute). At reset the window is back-filled with
    the reset observation (the clock running backwards); partial resets refill only the
    buildings asked.

    Args:
        k: window length in minutes. Defaults to ``20``.

    Keyword Args:
        fallback_c: reading used when a sensor reports NaN with no earlier reading.
            Defaults to ``22.0``.

    Examples:
        >>> from torchrl_hvac.transforms import SensorHistory
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_hvac.envs import make_building
        >>> env = TransformedEnv(make_building("four_zone", seed=0), SensorHistory(20))
        >>> env.reset()["history", "states"].shape
        torch.Size([20, 10])
        >>> td = env.rollout(2)  # the window after a 15-minute step ends on its last minute
        >>> bool((td["next", "history", "states"][1, -1, 1:5]
        ...       == td["next", "minutes", "sensor", "zone_temperature"][1, -2]).all())
        True
    """

    def __init__(
        self, k: int = DEFAULT_WINDOW_MINUTES, *, fallback_c: float = FALLBACK_TEMPERATURE_C
    ):
        if int(k) != k or k < 1:
            raise ValueError(f"history length k must be a positive integer, got {k}")
        super().__init__(in_keys=[keys.SENSOR_TEMPERATURE], out_keys=[keys.HISTORY_STATES])
        self.k = int(k)
        self.fallback_c = float(fallback_c)
        # Registered buffers (set on first use): state_dict, .to() and batched envs see them.
        self.register_buffer("_states", None)
        self.register_buffer("_max_airflow", None, persistent=False)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        row = history_row(tensordict_reset, self._max_airflow_kg_per_s())
        n = (row.shape[-1] - 2) // 2
        row = fill_missing(row, torch.full_like(row, self.fallback_c), n)
        # k + 1 rows: the k minutes before the reset minute (the output), then the reset minute.
        window = backfill(row, self.k + 1)
        partial = tensordict is not None and tensordict.get(keys.RESET, None) is not None
        if partial and self._states is not None and self._states.shape == window.shape:
            mask = _get_reset(keys.RESET, tensordict)
            window = torch.where(mask.reshape(-1, 1, 1), window, self._states)
        self._states = window
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        series = next_tensordict.get(keys.MINUTES, None) is not None
        rows = history_rows(next_tensordict, self._max_airflow_kg_per_s(), series=series)
        n = (rows.shape[-1] - 2) // 2
        if rows[:, :, 1 : 1 + n].isnan().any():
            filled, previous = [], self._states[:, -1]
            for row in rows.unbind(1):
                previous = fill_missing(row, previous, n)
                filled.append(previous)
            rows = torch.stack(filled, 1)
        self._states = torch.cat([self._states, rows], 1)[:, -(self.k + 1) :]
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


class DropMinuteSeries(Transform):
    """Removes the step's per-minute series (``"minutes"``) from the env's outputs and specs.

    Put it after the transforms that read the minutes (:class:`SensorFault`,
    :class:`SensorHistory`): the per-minute series then never reach a collector's batch or a
    replay buffer, which store one frame per control step. (TorchRL's ``ExcludeTransform``
    removes leaves only; ``"minutes"`` is a whole sub-tensordict.)

    Examples:
        >>> from torchrl_hvac.transforms import DropMinuteSeries, SensorHistory
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from torchrl_hvac.envs import make_building
        >>> env = TransformedEnv(make_building("four_zone", seed=0),
        ...                      Compose(SensorHistory(20), DropMinuteSeries()))
        >>> "minutes" in env.rollout(2).keys(), "minutes" in env.observation_spec.keys()
        (False, False)
    """

    def __init__(self):
        super().__init__(in_keys=[], out_keys=[])

    def _call(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict.exclude(keys.MINUTES)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return tensordict_reset.exclude(keys.MINUTES)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        if keys.MINUTES in observation_spec.keys():
            del observation_spec[keys.MINUTES]
        return observation_spec
