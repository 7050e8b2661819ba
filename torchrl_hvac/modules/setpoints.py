"""A setpoint Q-network and the zones' local loops as one per-minute policy.

A Q-network trained with setpoint actions (:class:`~torchrl_hvac.envs.BuildingConfig`
``setpoints_c``) picks each zone's setpoint once per control step, and the building runs each
zone's deadband loop around it every minute, inside the env step, on the zone's true reading.
That is fast for training, but it puts the loop where no sensor transform reaches: a faulty
sensor, the Hampel filter or FTF act on the step's minutes *after* the step, too late for the
loop. :class:`SetpointTracker` moves the loop out of the building and behind the stack: on a
one-minute stack (``make_env(..., step_minutes=1)``, airflow actions) it re-picks the setpoints
from ``"observation"`` every control step and, every minute, switches each zone's airflow on
``("estimate","zone_temperature")``, the temperature the controller reads (the raw reading, the
filter's or FTF's estimate). Without faults it is the building's own loop, minute for minute.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_hvac import keys
from torchrl_hvac.envs.building import deadband_on, setpoint_thresholds
from torchrl_hvac.transforms.actions import JointAction
from torchrl_hvac.transforms.pipeline import FEATURES


class SetpointTracker(TensorDictModuleBase):
    """Every control step a setpoint per zone from a Q-network; every minute the zones' loops.

    At each minute whose ``("kpi","minutes")`` (minutes since the building's reset) is a
    multiple of ``control_minutes`` it takes the Q-network's greedy joint action on
    ``"observation"`` as one setpoint index per zone (zone 1 the least significant digit, as
    :class:`~torchrl_hvac.transforms.JointAction`). Every minute each zone runs its top airflow
    level if ``("estimate","zone_temperature")`` is above ``setpoint + deadband_c``, none below
    ``setpoint − deadband_c``, and what ``("hvac","airflow")`` says it ran the minute before in
    between: the building's own loop (``setpoints_c`` of
    :class:`~torchrl_hvac.envs.BuildingConfig`), run on the reading the stack hands the
    controller. It writes the joint airflow ``"action"`` of a one-minute
    :func:`~torchrl_hvac.transforms.make_env` stack. The setpoints picked last are its only
    state (kept per building, so partial resets work: a building re-picks at its own minute 0).

    Args:
        qnet: a :class:`~torchrl_hvac.modules.QNet` over ``len(setpoints_c) ** n_zones`` joint
            setpoint actions (``len(setpoints_c)`` with ``shared_action``).

    Keyword Args:
        setpoints_c: the setpoints its actions index, °C.
        n_zones: zones of the building.
        deadband_c: the loop's half deadband, K. Defaults to ``0.4`` (the building's default).
        airflow_levels: the building's airflow levels per zone; "on" is the top one.
            Defaults to ``2``.
        control_minutes: minutes between setpoint choices. Defaults to ``15``.
        shared_action: the Q-network picks one setpoint that every zone takes. Defaults to
            ``False``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_hvac.modules import QNet, QNetConfig, SetpointTracker
        >>> qnet = QNet(QNetConfig(n_observations=3, n_actions=2, setpoints_c=(22.0, 23.0)))
        >>> policy = SetpointTracker(qnet, setpoints_c=(22.0, 23.0), n_zones=1)
        >>> td = TensorDict({"observation": torch.zeros(2, 3),
        ...                  ("estimate", "zone_temperature"): torch.tensor([[25.0], [20.0]]),
        ...                  ("hvac", "airflow"): torch.zeros(2, 1),
        ...                  ("kpi", "minutes"): torch.zeros(2, 1, dtype=torch.float64)}, [2])
        >>> policy(td)["action"]  # 25 °C is above either setpoint's band, 20 °C below
        tensor([1, 0])
    """

    in_keys = [keys.OBSERVATION, keys.ESTIMATE_TEMPERATURE, keys.AIRFLOW, keys.KPI_MINUTES]
    out_keys = [keys.ACTION]

    def __init__(
        self,
        qnet: nn.Module,
        *,
        setpoints_c: tuple[float, ...],
        n_zones: int,
        deadband_c: float = 0.4,
        airflow_levels: int = 2,
        control_minutes: int = 15,
        shared_action: bool = False,
    ):
        super().__init__()
        setpoints = tuple(float(c) for c in setpoints_c)
        if len(setpoints) < 2:
            raise ValueError(f"SetpointTracker needs at least 2 setpoints, got {setpoints_c!r}")
        self.choices = JointAction(n_zones, len(setpoints), shared=shared_action)
        n_actions = getattr(getattr(qnet, "config", None), "n_actions", None)
        if n_actions is not None and n_actions != self.choices.n_actions:
            raise ValueError(
                f"the Q-network has {n_actions} actions; {len(setpoints)} setpoints for "
                f"{n_zones} zones{' (shared)' if shared_action else ''} make "
                f"{self.choices.n_actions}"
            )
        if not deadband_c >= 0:
            raise ValueError(f"deadband_c must be >= 0 K, got {deadband_c!r}")
        if int(control_minutes) != control_minutes or control_minutes < 1:
            raise ValueError(f"control_minutes must be a positive integer, got {control_minutes}")
        self.qnet = qnet
        self.register_buffer("setpoints_c", torch.tensor(setpoints, dtype=torch.float32))
        self.airflow = JointAction(n_zones, airflow_levels)
        self.deadband_c, self.top_level = float(deadband_c), int(airflow_levels) - 1
        self.control_minutes = int(control_minutes)
        self._choice: torch.Tensor | None = None

    @classmethod
    def for_env(cls, qnet: nn.Module, env) -> SetpointTracker:
        """The tracker of ``qnet`` (its ``config.setpoints_c``) on a one-minute stack ``env``
        with airflow actions, or a clear error on any other stack."""
        config = env.base_env.config
        setpoints = tuple(getattr(qnet.config, "setpoints_c", ()))
        if not setpoints:
            raise ValueError("this Q-network picks airflow levels, not setpoints")
        if env.base_env.step_minutes != 1 or config.setpoints_c:
            raise ValueError(
                "SetpointTracker runs the zones' loops itself: it needs a one-minute stack with "
                f"airflow actions, got step_minutes={env.base_env.step_minutes} and "
                f"setpoints_c={config.setpoints_c}"
            )
        features = getattr(qnet.config, "features", "paper")
        if keys.RECENT_ESTIMATES in FEATURES[features]:
            raise ValueError(
                f"features={features!r} stacks the last control steps' frames, which a "
                "one-minute stack cannot build: track a Q-network that observes 'paper', "
                "'tariff' or 'mass'"
            )
        observed = env.observation_spec[keys.OBSERVATION].shape[-1]
        if observed != qnet.config.n_observations:
            raise ValueError(
                f"the Q-network has {qnet.config.n_observations} inputs; the env observes "
                f"{observed}"
            )
        return cls(
            qnet,
            setpoints_c=setpoints,
            n_zones=env.base_env.n_zones,
            deadband_c=config.setpoint_deadband_c,
            airflow_levels=config.airflow_levels,
            control_minutes=config.control_step_minutes,
            shared_action=bool(getattr(qnet.config, "shared_action", False)),
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        observation = tensordict.get(keys.OBSERVATION)
        estimate = tensordict.get(keys.ESTIMATE_TEMPERATURE)
        n = estimate.shape[-1]
        estimate, airflow = estimate.reshape(-1, n), tensordict.get(keys.AIRFLOW).reshape(-1, n)
        minutes = tensordict.get(keys.KPI_MINUTES).reshape(-1)
        pick = torch.remainder(minutes, self.control_minutes) == 0
        if self._choice is None or self._choice.shape != estimate.shape:
            self._choice = torch.zeros(estimate.shape, dtype=torch.int64)
            pick = torch.ones_like(pick)
        if bool(pick.any()):
            values = self.qnet(observation.reshape(estimate.shape[0], -1))
            choice = self.choices.to_levels(values.argmax(-1))
            self._choice = torch.where(pick.unsqueeze(-1), choice, self._choice)
        on_above, off_below = setpoint_thresholds(self.setpoints_c, self._choice, self.deadband_c)
        on = deadband_on(estimate, airflow > 0, on_above, off_below)
        action = self.airflow.to_joint(on.long() * self.top_level)
        return tensordict.set(keys.ACTION, action.reshape(batch))
