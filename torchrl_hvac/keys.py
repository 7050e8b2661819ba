"""Every TensorDict key used by torchrl-hvac, named once.

Nested keys are tuples, as in tensordict. Import the constants instead of writing the strings:
this module is the only place a key string appears.

Examples:
    >>> from torchrl_hvac import keys
    >>> keys.SENSOR_TEMPERATURE
    ('sensor', 'zone_temperature')
"""

ACTION = "action"
REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
RESET = "_reset"

SENSOR_TEMPERATURE = ("sensor", "zone_temperature")
SENSOR_FAULT = ("sensor", "fault")
TRUE_TEMPERATURE = ("truth", "zone_temperature")

OUTDOOR_TEMPERATURE = ("weather", "outdoor_temperature")
SOLAR_IRRADIANCE = ("weather", "solar_irradiance")
FORECAST_OUTDOOR_TEMPERATURE = ("forecast", "outdoor_temperature")
FORECAST_SOLAR_IRRADIANCE = ("forecast", "solar_irradiance")

HOUR_OF_DAY = ("time", "hour_of_day")
DAY_OF_WEEK = ("time", "day_of_week")

AIRFLOW = ("hvac", "airflow")
POWER = ("hvac", "power")
PRICE = ("tariff", "price")

KPI_VIOLATION_MINUTES = ("kpi", "violation_minutes")
KPI_VIOLATION_DEGREE_MINUTES = ("kpi", "violation_degree_minutes")
KPI_ENERGY = ("kpi", "energy_kwh")
KPI_COST = ("kpi", "cost")
KPI_MINUTES = ("kpi", "minutes")
KPI_KEYS = (
    KPI_VIOLATION_MINUTES,
    KPI_VIOLATION_DEGREE_MINUTES,
    KPI_ENERGY,
    KPI_COST,
    KPI_MINUTES,
)

HISTORY_STATES = ("history", "states")
PROPOSAL_PREDICTED = ("proposal", "predicted")
PROPOSAL_USE_PREDICTED = ("proposal", "use_predicted")
ESTIMATE_TEMPERATURE = ("estimate", "zone_temperature")
#: Each zone's thermal-mass temperature, estimated from an RC model (``MassEstimate``).
MASS_ESTIMATE = ("estimate", "mass_temperature")

OBSERVATION = "observation"

#: The estimates and airflows of the last control steps (oldest first, the current one last),
#: stacked by TorchRL's ``CatFrames`` for the ``"trend"`` observation.
RECENT_ESTIMATES = ("recent", "zone_temperature")
RECENT_AIRFLOW = ("recent", "airflow")

MAX_AIRFLOW = ("hvac", "max_airflow")  # per zone, in collected trajectories

#: The root of a step's per-minute series, ``[*B, T, ...]`` with T = the env's ``step_minutes``.
MINUTES = "minutes"
#: The per-minute keys a step carries under :data:`MINUTES`, with the same leaf names.
MINUTE_SERIES_KEYS = (
    SENSOR_TEMPERATURE,
    SENSOR_FAULT,
    TRUE_TEMPERATURE,
    OUTDOOR_TEMPERATURE,
    SOLAR_IRRADIANCE,
    HOUR_OF_DAY,
    AIRFLOW,
    POWER,
)


def minute_series(key: tuple[str, ...]) -> tuple[str, ...]:
    """The per-minute series of a per-minute key: ``("minutes", *key)``.

    Examples:
        >>> from torchrl_hvac.keys import SENSOR_TEMPERATURE, minute_series
        >>> minute_series(SENSOR_TEMPERATURE)
        ('minutes', 'sensor', 'zone_temperature')
    """
    return (MINUTES, *key)


class MissingKeyError(KeyError):
    """A :class:`KeyError` whose message prints as written (not quoted like a bare key)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def require(tensordict, key: str | tuple[str, ...], owner: object):
    """``tensordict[key]``, or a :class:`MissingKeyError` naming the key, the owner (a name, or an
    object whose class is named) and the keys the input has (the first 12): a transform's
    missing input, said plainly.

    Examples:
        >>> from torchrl_hvac.keys import MissingKeyError, require
        >>> from tensordict import TensorDict
        >>> try:
        ...     require(TensorDict({"a": 1}), ("sensor", "zone_temperature"), "SensorHistory")
        ... except MissingKeyError as err:
        ...     print(err)
        SensorHistory needs ('sensor', 'zone_temperature') in its input, which has a
    """
    value = tensordict.get(key, None)
    if value is None:
        present = sorted(map(str, tensordict.keys(True, True)))
        more = f" and {len(present) - 12} more" if len(present) > 12 else ""
        name = owner if isinstance(owner, str) else type(owner).__name__
        raise MissingKeyError(
            f"{name} needs {key!r} in its input, which has {', '.join(present[:12])}{more}"
        )
    return value
