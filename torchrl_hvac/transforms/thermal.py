"""What the walls hold: an estimate of each zone's thermal-mass temperature for the policy.

A zone's air follows its airflow within minutes; its walls, floor and furniture take a day
(the single-zone RC preset's slow mode is 26 h). Pre-cooling stores cold in that mass, and
the zone air a controller reads says little about it an hour after the cooling stops, so a
policy that sees only the air cannot tell a pre-cooled afternoon from one that is not.
:class:`MassEstimate` writes ``("estimate","mass_temperature")`` from an RC model's mass
nodes, driven by what the controller knows: the temperature it reads (the estimate, so it
runs behind the raw sensor, the Hampel filter or the fault-tolerant pair alike), the
measured weather and the scheduled gains. It never reads the simulator's state.

The mass nodes of the RC network exchange heat with their zone's air, the outdoor air and
the gains (:class:`~torchrl_hvac.envs.rc.RCNetwork`); the airflow acts on the air only. With
the air temperatures as an input, the mass is a linear system of its own, discretised
exactly per minute with the inputs held; over a control step the air input moves linearly
from the last reading to the new one. An episode starts with each zone's mass at its
reading, as the env starts every node of a zone at one temperature.

:class:`ValueShaping` uses that state for training: the bound's shadow prices of the air and
the walls make a potential, so the reward pays for cold when it is stored.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from torchrl_hvac import keys
from torchrl_hvac.envs.building import BuildingEnv
from torchrl_hvac.envs.rc import RCBuildingEnv


def _building(transform: Transform) -> BuildingEnv:
    """The building env under ``transform``, whose clock it keeps."""
    base = getattr(transform.parent, "base_env", None)
    if not isinstance(base, BuildingEnv):
        raise RuntimeError(
            f"{type(transform).__name__} keeps its clock from the building env: append it to "
            f"a TransformedEnv over a BuildingEnv, got {type(base).__name__}"
        )
    return base


class MassEstimate(Transform):
    """Writes ``("estimate","mass_temperature")`` ``[*B, n]``: each zone's mass node, from an
    RC model driven by the temperature the controller reads (module docstring).

    Append it after the estimate (:func:`~torchrl_hvac.transforms.make_env` does, for
    ``features="mass"``). Its clock is the building env's
    :attr:`~torchrl_hvac.envs.BuildingEnv.minute_of_year`, so the weather and gains it uses
    are those of the minutes just simulated.

    Args:
        model: the RC building whose mass nodes, weather and gains are used: the env's own
            building on RC, the RC preset of the same name on EnergyPlus or an FMU (an
            approximation, as for the MPC).

    Keyword Args:
        in_key: the air temperature it reads. Defaults to ``("estimate","zone_temperature")``.

    Raises:
        TypeError: for a model that is not an :class:`~torchrl_hvac.envs.rc.RCBuildingEnv`.

    Examples:
        >>> from torchrl_hvac.envs import Period
        >>> from torchrl_hvac.transforms import make_env
        >>> env = make_env("single_zone", period=Period("08-01", 1), features="mass", seed=0)
        >>> td = env.rollout(8)
        >>> td["next", "estimate", "mass_temperature"].shape
        torch.Size([8, 1])
    """

    def __init__(self, model: RCBuildingEnv, *, in_key=keys.ESTIMATE_TEMPERATURE):
        if not isinstance(model, RCBuildingEnv):
            raise TypeError(
                f"MassEstimate needs an RC model's mass nodes: got a {type(model).__name__}, "
                "expected an RCBuildingEnv (make_building(..., backend='rc'))"
            )
        super().__init__(in_keys=[in_key], out_keys=[keys.MASS_ESTIMATE])
        network = model.network
        n = model.n_zones
        k, b = network.heat_flow_matrices(torch.zeros(n, dtype=torch.float64))
        inverse_c = 1.0 / network.capacitances()
        a, b = inverse_c[:, None] * k, inverse_c[:, None] * b
        # dm/dt = A_mm m + [A_ma  B_m] [air; w]: one minute, inputs held (exact).
        p = b.shape[1]
        augmented = torch.zeros(n + n + p, n + n + p, dtype=torch.float64)
        augmented[:n, :n] = a[n:, n:]
        augmented[:n, n : 2 * n] = a[n:, :n]
        augmented[:n, 2 * n :] = b[n:]
        exp = torch.linalg.matrix_exp(augmented * network.step_s)
        self.n = n
        self.register_buffer("_phi", exp[:n, :n].T.contiguous())  # row-vector form
        self.register_buffer("_gamma_air", exp[:n, n : 2 * n].T.contiguous())
        self.register_buffer("_gamma_w", exp[:n, 2 * n :].T.contiguous())
        self._inputs = model.inputs  # the model's own table, shared
        #: where the walls start when the first reading is missing: the band's middle
        self._unknown_c = 0.5 * (model.config.comfort_low_c + model.config.comfort_high_c)
        self._mass: torch.Tensor | None = None  # [N, n] at the last call
        self._air: torch.Tensor | None = None  # [N, n] the reading at the last call

    def _reading(self, tensordict: TensorDictBase) -> torch.Tensor:
        reading = keys.require(tensordict, self.in_keys[0], type(self).__name__)
        return reading.reshape(-1, self.n).double()

    def _write(self, tensordict: TensorDictBase, shape) -> TensorDictBase:
        mass = self._mass.to(torch.float32).reshape(*shape, self.n)
        tensordict.set(keys.MASS_ESTIMATE, mass)
        return tensordict

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        reading = self._reading(tensordict_reset)
        shape = tensordict_reset.get(self.in_keys[0]).shape[:-1]
        start = torch.nan_to_num(reading, nan=self._unknown_c)
        mask = None if tensordict is None else tensordict.get(keys.RESET, None)
        if mask is None or self._mass is None or self._mass.shape != start.shape:
            self._mass, self._air = start.clone(), start.clone()
        else:
            fresh = mask.reshape(-1, 1)
            self._mass = torch.where(fresh, start, self._mass)
            self._air = torch.where(fresh, start, self._air)
        return self._write(tensordict_reset, shape)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self._mass is None:
            raise RuntimeError("MassEstimate stepped before a reset: reset the env first")
        reading = self._reading(next_tensordict)
        shape = next_tensordict.get(self.in_keys[0]).shape[:-1]
        new = torch.where(torch.isfinite(reading), reading, self._air)  # a dropout: hold
        building = _building(self)
        end = building.minute_of_year.reshape(-1)
        t = int(building.step_minutes)
        minutes = end[:, None] - t + torch.arange(t)  # [N, T] the minutes just simulated
        w = self._inputs.index_select(0, minutes.reshape(-1) % self._inputs.shape[0])
        w = w.view(*minutes.shape, -1).double()
        mass, old = self._mass, self._air
        for j in range(t):
            air = old + (new - old) * ((j + 0.5) / t)  # the air input, mid-minute
            mass = mass @ self._phi + air @ self._gamma_air + w[:, j] @ self._gamma_w
        self._mass, self._air = mass, new
        return self._write(next_tensordict, shape)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("MassEstimate is stateful: append it to an env, it has no offline use")

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = observation_spec[self.in_keys[0]].shape[-1]
        observation_spec[keys.MASS_ESTIMATE] = Unbounded(shape=(*observation_spec.shape, n))
        return observation_spec


class ValueShaping(Transform):
    """Adds a potential-based shaping term to the reward (Ng, Harada and Russell, 1999):
    ``r + γ Φ(s') − Φ(s)`` with ``Φ(s) = −α Σⱼ ν(t)ⱼ (xⱼ − T_ref)``, the bound's shadow prices
    ``ν`` (:func:`~torchrl_hvac.control.values.state_values`, $/K by time of week) on the
    state the controller reads: each zone's estimate and its mass temperature.

    ``Φ`` is a linear estimate of the cost-to-go in the reward's units, so cold stored in the
    walls earns its worth when it is stored, not hours later at the afternoon peak when the
    cooling it saves is not spent. A term of this form leaves the optimal policy of the
    discounted problem unchanged, whatever ``ν`` is (its sum along a trajectory telescopes to
    ``γᵀ Φ(s_T) − Φ(s_0)``); it changes only how fast Q-learning sees the payoff. It is a
    training signal: evaluate on the unshaped reward.

    Append it after :class:`MassEstimate`, before any reward offset.

    Args:
        values: the shadow prices, on the building's control step.

    Keyword Args:
        cost_weight: α, the reward's weight on cost ($ to reward units).
        gamma: γ, the discount of the loss that learns on these rewards.
        reference_c: ``T_ref``; any constant leaves the optimum unchanged, and one near the
            temperatures the zones keep makes the term small. Defaults to ``23.8``, the top
            of the comfort band.
        scale: multiplies ``Φ``; ``1`` is the bound's cost-to-go as it is. Defaults to
            ``1.0``.

    Raises:
        ValueError: for a table that is not ``[7, steps per day, 2 · zones]``, a ``gamma``
            outside ``(0, 1]`` or a ``scale`` that is not positive.
    """

    def __init__(
        self,
        values,
        *,
        cost_weight: float,
        gamma: float,
        reference_c: float = 23.8,
        scale: float = 1.0,
    ):
        table = torch.as_tensor(values.table, dtype=torch.float64)
        steps = 24 * 60 // int(values.step_minutes)
        if table.dim() != 3 or table.shape[:2] != (7, steps) or table.shape[2] % 2:
            raise ValueError(
                f"the shadow prices must be [7, {steps}, 2 * zones], got {tuple(table.shape)}"
            )
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        if not scale > 0.0:
            raise ValueError(f"scale must be > 0, got {scale}")
        super().__init__(
            in_keys=[keys.ESTIMATE_TEMPERATURE, keys.MASS_ESTIMATE], out_keys=[keys.REWARD]
        )
        self.n, self.step_minutes = table.shape[2] // 2, int(values.step_minutes)
        self.weight = scale * cost_weight  # Φ's factor on −ν · (x − T_ref)
        self.gamma, self.reference = gamma, reference_c
        # every control step of the year -> its row of the flattened table
        dow, step = values.index(np.arange(0, 365 * 24 * 60, self.step_minutes))
        self.register_buffer("_row", torch.as_tensor(dow * steps + step))
        self.register_buffer("_table", table.reshape(7 * steps, -1))
        self._potential: torch.Tensor | None = None  # [N] Φ at the last call

    def potential(self, tensordict: TensorDictBase, minute_of_year: torch.Tensor) -> torch.Tensor:
        """``Φ`` ``[N]`` of the state in ``tensordict`` at those minutes (flat over the batch)."""
        owner = type(self).__name__
        air = keys.require(tensordict, keys.ESTIMATE_TEMPERATURE, owner).reshape(-1, self.n)
        mass = keys.require(tensordict, keys.MASS_ESTIMATE, owner).reshape(-1, self.n)
        x = torch.cat([air, mass], -1).double() - self.reference
        step = (minute_of_year.reshape(-1) // self.step_minutes) % self._row.shape[0]
        nu = self._table.index_select(0, self._row.index_select(0, step))
        return -self.weight * (nu * x).sum(-1)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        now = self.potential(tensordict_reset, _building(self).minute_of_year)
        mask = None if tensordict is None else tensordict.get(keys.RESET, None)
        if mask is None or self._potential is None or self._potential.shape != now.shape:
            self._potential = now
        else:
            self._potential = torch.where(mask.reshape(-1), now, self._potential)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self._potential is None:
            raise RuntimeError("ValueShaping stepped before a reset: reset the env first")
        after = self.potential(next_tensordict, _building(self).minute_of_year)
        reward = next_tensordict.get(keys.REWARD)
        shaping = (self.gamma * after - self._potential).to(reward.dtype)
        next_tensordict.set(keys.REWARD, reward + shaping.reshape(reward.shape))
        self._potential = after
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("ValueShaping is stateful: append it to an env, it has no offline use")
