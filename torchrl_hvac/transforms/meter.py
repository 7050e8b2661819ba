"""The HVAC meter as a second witness of the zone temperatures (analytical redundancy).

A zone temperature sensor is the only direct reading of its zone, but not the only evidence:
a fan coil that blows ``ṁ`` kg/s of supply air at ``T_s`` into a zone at ``T`` removes
``ṁ c_p (T − T_s)`` of heat, and the building's electric meter (``("hvac","power")``, what
the plant drew) pays for it at the chiller's COP. With every zone's airflow known, the meter
is one more equation in the zone temperatures every minute. A sensor that lies, however
plausibly and slowly (a ramp of 1 K an hour, an adversary walking the reading away), makes
the heat balance of what the controller believes disagree with what the meter reads while
that zone's fan runs. This is the virtual-sensor check of HVAC fault detection; here it is
what catches the lies the closed loop's own rules cannot tell from a zone that moves
(docs/predictor.md, "The meter as a second witness").

:class:`MeterModel` is the meter's equation, linear in the minute's mean temperatures::

    P = base + Σᵢ ṁᵢ (gainᵢ · T̄ᵢ + offsetᵢ)        (kW, ṁ in kg/s, T̄ the minute's mean °C)
    T̄ᵢ = wᵢ · Tᵢ(end of the minute) + (1 − wᵢ) · Tᵢ(start)

from the plant's nameplate (:meth:`MeterModel.of`: ``gain = c_p / COP``, ``offset = fan
power per kg/s − gain · T_s``, ``w = ½``, exactly the RC env's meter) or fitted by least
squares to a healthy stretch of readings (:meth:`MeterModel.fit`, for any other plant whose
meter is that linear). EnergyPlus's ideal loads meter a zone temperature of their own within
the minute, not the mean of its ends: on its airflow actuation the nameplate is 23 W RMS off
on the one-zone DQN's July week, a fit with ``w = ½`` on the pair's training days 11 W, and
the fit of ``w`` too 4 W (``benchmarks/meter_witness.py``).

:class:`MeterCheck` runs after the closed loop's estimate
(:class:`~torchrl_hvac.transforms.ClosedLoopEstimate`) and tracks, per zone, ``δ`` = the truth
minus what the loop shows, and its lean (K per minute: a ramp's rate), with Kalman filters over
the step's minutes whose measurement is the meter's residual against the heat balance (a meter
that pays mostly for the minute's start, ``w < ½`` as EnergyPlus's, witnesses δ as it stood
before the minute, and is read before the minute moves δ on). One
meter is one equation a minute for n zones, so the check keeps a bank of filters, one per
hypothesis (multiple-model fault isolation, under the single-fault assumption of building
FDD): "no sensor lies", and for each zone "this zone's sensor lies". In every hypothesis the
zones the loop runs free (their readings rejected) carry a δ too, as the predictor's free run
drifts (``drift_k`` a minute); a zone the hypothesis blames carries a δ that moves little
(``steady_k``) but may lean (``lean_k``); every other zone is held at δ = 0. Each filter scores
how well it predicts the meter (its log-likelihood, forgotten over ``memory_minutes`` of
minutes with a fan running), and the controller is shown the estimate corrected by the best
hypothesis, which must beat "no sensor lies" by ``prior_nats`` to blame a zone. Where no fan
runs the meter says nothing and every δ is held. The loop's margin on a zone it runs free
(``margin``) is taken off before the heat balance and put back on the corrected estimate. A
zone whose loop takes its reading again after running free starts again at δ = 0 within
``rejoin_k``. A
minute whose correction of a zone exceeds ``threshold_k`` counts as that zone's reading
rejected (``("proposal","use_predicted")``, for the detection metrics). A lie is told from a
neighbour's by how the residual follows that zone's own airflow as the controller changes it.

Limits: a meter that also lies, or a plant whose power is not linear in the zone
temperatures (a chiller whose COP moves with the weather, a fan with a curve) needs its own
:class:`MeterModel` (fitted) and a ``noise_kw`` that covers its error; a zone whose fan is off
is not seen by the meter, so a lie that keeps the fan off (the adversary's reading of a cool
zone) is caught only while it runs; and lies on several zones at once are blamed on the one
zone that best explains them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import Transform

from torchrl_hvac import keys
from torchrl_hvac.envs.rc import AIR_HEAT_CAPACITY_J_PER_KG_K
from torchrl_hvac.transforms.closed_loop import Reanchor, margin_of


@dataclass(frozen=True)
class MeterModel:
    """The meter's equation ``P = base + Σᵢ ṁᵢ (gainᵢ · T̄ᵢ + offsetᵢ)`` (module docstring).

    Keyword Args:
        gain_kw: per zone, kW per (kg/s · K): ``c_p / COP / 1000`` for a fan coil fed by a
            chiller of that COP.
        offset_kw: per zone, kW per kg/s: the fan's power less ``gain · T_s``.
        base_kw: what the meter reads with every fan off. Defaults to ``0.0``.
        end_weight: per zone, the weight ``w`` of the minute's end in the temperature the
            meter pays for (the rest is its start's). Defaults to ``()``: ½ each, the mean.

    Examples:
        >>> from torchrl_hvac.envs import make_building
        >>> from torchrl_hvac.transforms.meter import MeterModel
        >>> model = MeterModel.of(make_building("single_zone"))
        >>> round(model.gain_kw[0], 4), round(model.offset_kw[0], 3)
        (0.335, -2.85)
    """

    gain_kw: tuple[float, ...]
    offset_kw: tuple[float, ...]
    base_kw: float = 0.0
    end_weight: tuple[float, ...] = ()

    def __post_init__(self):
        if not self.end_weight:
            object.__setattr__(self, "end_weight", (0.5,) * len(self.gain_kw))
        if len(self.gain_kw) != len(self.offset_kw) or not self.gain_kw:
            raise ValueError(
                f"a meter model needs one gain and one offset per zone, got "
                f"{len(self.gain_kw)} gains and {len(self.offset_kw)} offsets"
            )
        if len(self.end_weight) != len(self.gain_kw) or not all(
            0.0 < w <= 1.0 for w in self.end_weight
        ):
            raise ValueError(
                f"a meter model's end weights are one per zone in (0, 1] (a meter that pays "
                f"for a temperature within the minute), got {list(self.end_weight)} for "
                f"{len(self.gain_kw)} zones"
            )
        if not all(g > 0 for g in self.gain_kw):
            raise ValueError(
                f"a meter model's gains are c_p / COP, kW per (kg/s K), and must be > 0; got "
                f"{list(self.gain_kw)}"
            )

    @property
    def n_zones(self) -> int:
        return len(self.gain_kw)

    @classmethod
    def of(cls, env) -> MeterModel:
        """The nameplate model of the RC env's meter: its chiller's COP, its fans' power per
        kg/s and its supply air temperature, which are exactly what its power is made of.

        Raises:
            ValueError: for any other env. EnergyPlus's airflow actuation meters the ideal
                loads' sensible cooling by the same convention, but EnergyPlus takes moist
                air's heat capacity and its own timestep averages, and the nameplate is 23 W
                RMS off there (0.23 K of a single zone's reading; fitted, 7 W and 0.07 K,
                ``benchmarks/meter_witness.py``): fit the meter with :meth:`fit`.
        """
        from torchrl_hvac.envs.rc import RCBuildingEnv

        base = getattr(env, "base_env", env)
        if not isinstance(base, RCBuildingEnv):
            raise ValueError(
                f"MeterModel.of knows the RC env's meter exactly; got a {type(base).__name__}: "
                "fit the meter of this plant with MeterModel.fit(trajectory) on a stretch of "
                "healthy readings (make_env(..., meter=...)), or keep one with a trained pair "
                "(torchrl-hvac fit-meter)"
            )
        plant = base.network.parameters
        return cls.nameplate(
            plant.cooling_cop,
            plant.fan_power_w_per_kg_per_s,
            base.config.supply_air_temperature_c,
            base.n_zones,
        )

    @classmethod
    def nameplate(
        cls, cooling_cop: float, fan_power_w_per_kg_per_s: float, supply_c: float, n_zones: int
    ) -> MeterModel:
        """The model of fan coils fed by a chiller of ``cooling_cop``, their fans drawing
        ``fan_power_w_per_kg_per_s``, supplying air at ``supply_c`` to ``n_zones`` zones."""
        gain = AIR_HEAT_CAPACITY_J_PER_KG_K / cooling_cop / 1000.0
        offset = fan_power_w_per_kg_per_s / 1000.0 - gain * float(supply_c)
        return cls((gain,) * n_zones, (offset,) * n_zones)

    @classmethod
    def fit(cls, trajectory: TensorDictBase) -> MeterModel:
        """The model that best explains a healthy per-minute ``trajectory`` ``[*B, T + 1]``
        (with ``("sensor","zone_temperature")``, ``("hvac","airflow")`` in kg/s and
        ``("hvac","power")``; :func:`~torchrl_hvac.trainers.data.collect` of a building
        whose sensors are sound), by least squares: per zone the gain and the offset, and the
        base, for the end weight ``w`` (one for the meter, its convention) that fits best,
        searched over (0, 1] to 0.002.

        Raises:
            MissingKeyError: for a trajectory without those keys.
            ValueError: for one of fewer than 2 minutes, or whose airflow never varies
                enough to tell the zones apart (a rank-deficient fit), or whose fit is no
                meter of cooling (a gain ≤ 0).
        """
        temperature = keys.require(trajectory, keys.SENSOR_TEMPERATURE, "MeterModel.fit")
        airflow = keys.require(trajectory, keys.AIRFLOW, "MeterModel.fit")
        power = keys.require(trajectory, keys.POWER, "MeterModel.fit")
        if temperature.shape[-2] < 2:
            raise ValueError(
                f"MeterModel.fit needs a trajectory of at least 2 minutes, got "
                f"{temperature.shape[-2]}"
            )
        n = temperature.shape[-1]
        t = temperature.double().reshape(-1, temperature.shape[-2], n)
        u = airflow.double().reshape(t.shape)[:, 1:]
        y = power.double().reshape(t.shape[0], -1)[:, 1:].reshape(-1, 1)

        def design(w: float) -> torch.Tensor:
            mean = w * t[:, 1:] + (1 - w) * t[:, :-1]
            x = torch.cat([u * mean, u, torch.ones_like(u[..., :1])], -1)
            return x.reshape(-1, 2 * n + 1)

        ok = torch.isfinite(design(0.5)).all(-1) & torch.isfinite(y[:, 0])
        y = y[ok]
        if int(torch.linalg.matrix_rank(design(0.5)[ok])) < 2 * n + 1:
            raise ValueError(
                "MeterModel.fit cannot tell the zones apart on this trajectory: every zone's "
                "airflow must vary on its own (run it with random or rule airflow)"
            )

        def solve(w: float) -> tuple[float, torch.Tensor]:
            x = design(w)[ok]
            coef = torch.linalg.lstsq(x, y).solution
            return float((y - x @ coef).pow(2).sum()), coef[:, 0]

        # The end weight is the meter's convention, one for every zone: the best of a search
        # over (0, 1], each candidate's gains and offsets by least squares.
        grid = torch.linspace(0.0, 1.0, 41).tolist()
        best = min(grid, key=lambda w: solve(w)[0])
        fine = torch.linspace(max(best - 0.025, 0.0), min(best + 0.025, 1.0), 26).tolist()
        weight = max(min(fine, key=lambda w: solve(w)[0]), 1e-3)
        coef = solve(weight)[1]
        if not bool((coef[:n] > 0).all()):
            raise ValueError(
                f"MeterModel.fit found no meter of cooling on this trajectory (gains "
                f"{coef[:n].tolist()} kW per kg/s K, which must be > 0): is its power the HVAC's?"
            )
        return cls(
            tuple(coef[:n].tolist()),
            tuple(coef[n : 2 * n].tolist()),
            float(coef[2 * n]),
            (weight,) * n,
        )

    def mean_of(self, start_c: torch.Tensor, end_c: torch.Tensor) -> torch.Tensor:
        """The temperatures ``[..., n]`` the meter pays for over a minute from ``start_c`` to
        ``end_c``: ``w · end + (1 − w) · start``."""
        w = end_c.new_tensor(self.end_weight)
        return w * end_c + (1 - w) * start_c

    def error_w(self, trajectory: TensorDictBase) -> float:
        """The meter's RMS error against this model over a per-minute ``trajectory`` (the keys
        :meth:`fit` reads), W."""
        temperature = keys.require(trajectory, keys.SENSOR_TEMPERATURE, "MeterModel.error_w")
        airflow = keys.require(trajectory, keys.AIRFLOW, "MeterModel.error_w")
        power = keys.require(trajectory, keys.POWER, "MeterModel.error_w")
        t = temperature.double()
        mean = self.mean_of(t[..., :-1, :], t[..., 1:, :])
        error = power.double()[..., 1:, :] - self.predict(airflow.double()[..., 1:, :], mean)
        error = error[torch.isfinite(error)]
        return float(1000 * error.pow(2).mean().sqrt())

    def as_dict(self) -> dict:
        """The model as JSON-able numbers (:meth:`from_dict` reads them back)."""
        return {
            "gain_kw": list(self.gain_kw),
            "offset_kw": list(self.offset_kw),
            "base_kw": self.base_kw,
            "end_weight": list(self.end_weight),
        }

    @classmethod
    def from_dict(cls, entry, where: str = "a meter model") -> MeterModel:
        """The model :meth:`as_dict` wrote.

        Raises:
            ValueError: for anything else, naming ``where`` it came from.
        """
        expected = "{'gain_kw': [...], 'offset_kw': [...], 'base_kw': x, 'end_weight': [...]}"
        try:
            return cls(
                tuple(float(g) for g in entry["gain_kw"]),
                tuple(float(o) for o in entry["offset_kw"]),
                float(entry.get("base_kw", 0.0)),
                tuple(float(w) for w in entry.get("end_weight", ())),
            )
        except (KeyError, TypeError, AttributeError) as err:
            raise ValueError(f"{where} must be {expected}, got {entry!r} ({err!r})") from None
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def predict(self, airflow: torch.Tensor, mean_c: torch.Tensor) -> torch.Tensor:
        """The meter's reading ``[..., 1]`` kW for airflow ``[..., n]`` kg/s and the minute's
        mean temperatures ``[..., n]`` °C."""
        gain = airflow.new_tensor(self.gain_kw)
        offset = airflow.new_tensor(self.offset_kw)
        return self.base_kw + (airflow * (gain * mean_c + offset)).sum(-1, keepdim=True)


def _lean_step(cov: torch.Tensor, n: int) -> torch.Tensor:
    """``F P Fᵀ`` for the state ``[δ, lean]`` with ``F = [[I, I], [0, I]]`` (a minute)."""
    top = cov[..., :n, :] + cov[..., n:, :]
    rows = torch.cat([top, cov[..., n:, :]], -2)
    return torch.cat([rows[..., :n] + rows[..., n:], rows[..., n:]], -1)


class MeterCheck(Transform):
    """Corrects the estimate the controller reads by the meter's heat balance (module
    docstring), minute by minute over a step's ``("minutes", ...)`` series.

    Append it right after :class:`~torchrl_hvac.transforms.ClosedLoopEstimate` (whose
    per-minute estimates it reads), before the minutes are dropped;
    :func:`~torchrl_hvac.transforms.make_env` does, for a rule with ``meter_k``
    (:class:`~torchrl_hvac.transforms.closed_loop.Reanchor`).

    Args:
        model: the meter's equation (:class:`MeterModel`).

    Keyword Args:
        threshold_k: a minute whose correction of a zone exceeds this, K, counts as its
            reading rejected. Defaults to ``0.2``.
        noise_kw: the meter model's error, kW (the filters' measurement noise).
            Defaults to ``0.01``.
        drift_k: how far a zone the loop runs free may drift from the truth in a minute, K.
            Defaults to ``0.02``.
        steady_k: how far a blamed zone's lie may move in a minute besides its lean, K.
            Defaults to ``0.002``.
        lean_k: how much a blamed zone's lean may change in a minute, K per minute.
            Defaults to ``0.0005``.
        rejoin_k: the spread of a zone's δ when it takes its reading again, K.
            Defaults to ``0.1``.
        memory_minutes: how long, in minutes with a fan running, a hypothesis's fit is
            remembered. Defaults to ``60``.
        prior_nats: how much better than "no sensor lies" a hypothesis must fit the meter to
            blame a zone (log-likelihood). Defaults to ``4``.
        margin: the loop's margin, ``(k, k per hour, most k)``
            (:class:`~torchrl_hvac.transforms.closed_loop.Reanchor`'s ``margin_k``,
            ``margin_k_per_hour``, ``margin_max_k``), or ``None`` for a loop without one. A
            zone the loop runs free is shown its estimate moved toward the nearer edge of
            ``band_c`` by ``min(k + k per hour × hours free, most k)``; the check takes that
            margin off before the heat balance and puts it back on the corrected estimate.
            Defaults to ``None``.
        band_c: the comfort band the margin pushes toward the edges of, ``(low, high)`` °C.
            Defaults to ``(19.0, 24.0)``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac import pretrained
        >>> from torchrl_hvac.envs import Period
        >>> from torchrl_hvac.transforms import RampAttack, make_env
        >>> from torchrl_hvac.transforms.closed_loop import Reanchor
        >>> env = make_env("single_zone", faults=[RampAttack(1.0, 120)], seed=0,
        ...                period=Period("08-01", 1), reanchor=Reanchor(meter_k=0.2),
        ...                predictor=pretrained.load("single_zone", "predictor"),
        ...                selector=pretrained.load("single_zone", "selector"))
        >>> td = env.reset()
        >>> for _ in range(6):  # an hour and a half with the fan on: the ramp is 1.5 K off
        ...     td = env.step(td.set("action", torch.tensor(1)))["next"]
        >>> lie = td["sensor", "zone_temperature"] - td["truth", "zone_temperature"]
        >>> seen = td["estimate", "zone_temperature"] - td["truth", "zone_temperature"]
        >>> bool(lie.abs() > 1.4), bool(seen.abs() < 0.1)
        (True, True)
    """

    def __init__(
        self,
        model: MeterModel,
        *,
        threshold_k: float = 0.2,
        noise_kw: float = 0.01,
        drift_k: float = 0.02,
        steady_k: float = 0.002,
        lean_k: float = 0.0005,
        rejoin_k: float = 0.1,
        memory_minutes: float = 60.0,
        prior_nats: float = 4.0,
        margin: tuple[float, float, float] | None = None,
        band_c: tuple[float, float] = (19.0, 24.0),
    ):
        for name, value in (
            ("threshold_k", threshold_k),
            ("noise_kw", noise_kw),
            ("drift_k", drift_k),
            ("steady_k", steady_k),
            ("lean_k", lean_k),
            ("rejoin_k", rejoin_k),
            ("memory_minutes", memory_minutes),
            ("prior_nats", prior_nats),
        ):
            if not value > 0:
                raise ValueError(f"MeterCheck's {name} must be > 0, got {value}")
        super().__init__(
            in_keys=[keys.ESTIMATE_TEMPERATURE],
            out_keys=[keys.ESTIMATE_TEMPERATURE, keys.PROPOSAL_USE_PREDICTED],
        )
        self.model = model
        self.threshold_k, self.noise_kw = float(threshold_k), float(noise_kw)
        self.drift_k, self.steady_k, self.lean_k = float(drift_k), float(steady_k), float(lean_k)
        self.rejoin_k, self.prior_nats = float(rejoin_k), float(prior_nats)
        self.forget = math.exp(-1.0 / float(memory_minutes))
        if margin is not None and not (0 <= margin[0] <= margin[2] and margin[1] >= 0):
            raise ValueError(
                f"MeterCheck's margin is (k, k per hour, most k) with 0 <= k <= most k and "
                f"k per hour >= 0, got {margin}"
            )
        self.margin, self.band_c = margin, (float(band_c[0]), float(band_c[1]))
        self._margin_rule = None  # the loop's margin, as the loop computes it
        if margin is not None:
            first, per_hour, most = (float(v) for v in margin)
            self._margin_rule = Reanchor(
                margin_k=first, margin_k_per_hour=per_hour, margin_max_k=most, margin_band_c=band_c
            )
        n = model.n_zones
        #: [H, n]: the zone each hypothesis blames (row 0 blames none)
        self._blame = torch.cat([torch.zeros(1, n, dtype=torch.bool), torch.eye(n).bool()])
        self._state: dict[str, torch.Tensor] | None = None
        # a meter of mostly the minute's start (EnergyPlus's ideal loads) is read before δ
        # moves on; one of its mean or end after
        self._reads_start = max(model.end_weight) < 0.5

    def _zones(self, value: torch.Tensor) -> torch.Tensor:
        n = self.model.n_zones
        if value.shape[-1] != n:
            raise ValueError(
                f"MeterCheck's meter model has {n} zones, the estimate has {value.shape[-1]}"
            )
        return value.reshape(-1, n)

    def _fresh(self, shown: torch.Tensor, free: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every hypothesis at δ = 0 with nothing held against it, at the estimates ``shown``."""
        count, n = shown.shape
        h = self._blame.shape[0]
        return {
            "delta": torch.zeros(count, h, 2 * n, dtype=torch.float64),  # δ, then its lean
            "cov": torch.zeros(count, h, 2 * n, 2 * n, dtype=torch.float64),
            "score": torch.zeros(count, h, dtype=torch.float64),
            "last": shown.double().unsqueeze(1).expand(count, h, n).clone(),
            "free": free.clone(),
            "free_for": torch.zeros(count, n, dtype=torch.float64),  # minutes run free
        }

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        owner = type(self).__name__
        shown = self._zones(keys.require(tensordict_reset, keys.ESTIMATE_TEMPERATURE, owner))
        free = keys.require(tensordict_reset, keys.PROPOSAL_USE_PREDICTED, owner)
        state = self._fresh(shown, free.reshape(shown.shape))
        mask = None if tensordict is None else tensordict.get(keys.RESET, None)
        old = self._state
        if mask is not None and old is not None and old["free"].shape == state["free"].shape:
            fresh = mask.reshape(-1)
            for name, value in state.items():
                where = fresh.reshape(-1, *([1] * (value.dim() - 1)))
                state[name] = torch.where(where, value, old[name])
        self._state = state
        return tensordict_reset

    def _minute(self, state, shown, free, airflow, power):
        """One minute of every hypothesis's filter; returns ``(shown, flagged)`` ``[N, n]``:
        the estimate corrected by the hypothesis that best explains the meter, and the zones
        it corrects by more than ``threshold_k``."""
        free_for = torch.where(free, state["free_for"] + 1, 0.0)
        state["free_for"] = free_for
        shown = shown - self._margin_of(shown, free_for)  # the loop's own estimate
        n = shown.shape[-1]
        delta, cov = state["delta"], state["cov"]
        paid = airflow * airflow.new_tensor(self.model.gain_kw)  # [N, n] kW per K over a minute
        w = airflow.new_tensor(self.model.end_weight)
        informed = ((paid > 0).any(-1) & torch.isfinite(power[:, 0])).unsqueeze(-1)
        if self._reads_start:
            # The meter pays mostly for the minute's start: it witnesses δ as it stood before
            # this minute (and the lean over the share it pays of the minute's end), so it is
            # read before the minute moves δ on. The loop's own estimate a minute ago is the
            # last corrected end less its δ (the same in every hypothesis).
            before = state["last"][:, 0] - delta[:, 0, :n]
            residual = power - self.model.predict(airflow, self.model.mean_of(before, shown))
            h = torch.cat([paid, paid * w], -1).unsqueeze(1)  # [N, 1, 2n]
            delta, cov, fit = self._witness(delta, cov, h, residual.unsqueeze(1), informed)
            delta, cov = self._advance(delta, cov, state, free)
        else:
            # The meter against the heat balance of each hypothesis's truth: the minute's mean
            # of the last minute's corrected end and this one's (the loop's estimate plus δ).
            delta, cov = self._advance(delta, cov, state, free)
            mean = self.model.mean_of(state["last"], shown.unsqueeze(1))
            residual = power.unsqueeze(1) - self.model.predict(airflow.unsqueeze(1), mean)
            h = torch.cat([paid * w, torch.zeros_like(paid)], -1).unsqueeze(1)
            delta, cov, fit = self._witness(delta, cov, h, residual, informed)
        score = torch.where(informed, self.forget * state["score"] + fit, state["score"])
        corrected = shown.unsqueeze(1) + delta[..., :n]  # [N, H, n]
        state.update(delta=delta, cov=cov, score=score, last=corrected, free=free)
        prior = torch.full_like(score[:1], self.prior_nats)
        prior[:, 0] = 0.0
        best = (score - prior).argmax(-1)  # [N]
        rows = torch.arange(best.shape[0])
        out, flagged = corrected[rows, best], delta[rows, best, :n].abs() > self.threshold_k
        return out + self._margin_of(out, free_for), flagged

    def _advance(self, delta, cov, state, free):
        """Every hypothesis's ``(δ, lean)`` and covariance a minute on: δ moves by its lean,
        the zones it does not let lean are pinned at 0, a zone the loop takes again starts
        afresh within ``rejoin_k``."""
        n = free.shape[-1]
        member = free.unsqueeze(1) | self._blame  # [N, H, n] the zones each lets lean
        rejoined = (state["free"] & ~free).unsqueeze(1)  # the loop took the reading again
        two = torch.cat([member, member], -1)
        cut = ~torch.cat([member & ~rejoined] * 2, -1)  # pinned at 0, or starting afresh
        delta = torch.cat([delta[..., :n] + delta[..., n:], delta[..., n:]], -1)  # δ += lean
        cov = _lean_step(cov, n)
        moving = torch.where(free, self.drift_k, self.steady_k).unsqueeze(1) ** 2
        lean = torch.full_like(moving, self.lean_k**2)
        noise = torch.cat([moving, lean], -1) * two
        start = torch.cat([torch.full_like(moving, self.rejoin_k**2), lean], -1) * two
        keep = (~cut).double()
        delta = delta * keep
        cov = cov * keep.unsqueeze(-1) * keep.unsqueeze(-2)
        return delta, cov + torch.diag_embed(torch.where(cut, start, noise).expand_as(delta))

    def _witness(self, delta, cov, h, residual, informed):
        """The meter's minute as every hypothesis's measurement ``residual`` ``[N, H, 1]`` =
        ``h · (δ, lean)`` + noise (where ``informed``: a fan runs and the meter reads);
        returns ``(δ, cov, log-likelihood)``."""
        ph = (cov @ h.unsqueeze(-1)).squeeze(-1)  # [N, H, 2n]
        s = (h * ph).sum(-1) + self.noise_kw**2  # [N, H]
        innovation = torch.nan_to_num(residual.squeeze(-1) - (h * delta).sum(-1))
        k = torch.where(informed.unsqueeze(-1), ph / s.unsqueeze(-1), 0.0)
        delta = delta + k * innovation.unsqueeze(-1)
        cov = cov - k.unsqueeze(-1) * ph.unsqueeze(-2)
        cov = 0.5 * (cov + cov.transpose(-1, -2))
        return delta, cov, -0.5 * (innovation**2 / s + torch.log(s))

    def _margin_of(self, value: torch.Tensor, minutes: torch.Tensor) -> torch.Tensor:
        """The loop's margin ``[N, n]`` after ``minutes`` without a reading (0 where none)."""
        if self._margin_rule is None:
            return torch.zeros_like(value)
        return margin_of(self._margin_rule, value, minutes)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self._state is None:
            raise RuntimeError("MeterCheck stepped before a reset: reset the env first")
        owner = type(self).__name__
        minutes = next_tensordict.get(keys.MINUTES, None)
        if minutes is None or minutes.get(keys.ESTIMATE_TEMPERATURE, None) is None:
            raise RuntimeError(
                "MeterCheck reads each minute's estimate under ('minutes', 'estimate', "
                "'zone_temperature'): append it right after ClosedLoopEstimate, before the "
                "minutes are dropped"
            )
        shown_series = minutes.get(keys.ESTIMATE_TEMPERATURE)
        shape = shown_series.shape
        n, t = shape[-1], shape[-2]
        shown = self._zones(shown_series).reshape(-1, t, n).double()
        free = keys.require(minutes, keys.PROPOSAL_USE_PREDICTED, owner).reshape(-1, t, n)
        airflow = keys.require(minutes, keys.AIRFLOW, owner).reshape(-1, t, n).double()
        power = keys.require(minutes, keys.POWER, owner).reshape(-1, t, 1).double()
        corrected, flagged = [], []
        for j in range(t):
            now, flag = self._minute(
                self._state, shown[:, j], free[:, j], airflow[:, j], power[:, j]
            )
            corrected.append(now)
            flagged.append(flag)
        estimate = torch.stack(corrected, 1).to(shown_series.dtype).reshape(shape)
        rejected = (free | torch.stack(flagged, 1)).reshape(shape)
        minutes.set(keys.ESTIMATE_TEMPERATURE, estimate)
        minutes.set(keys.PROPOSAL_USE_PREDICTED, rejected)
        top = next_tensordict.get(keys.ESTIMATE_TEMPERATURE).shape
        next_tensordict.set(keys.ESTIMATE_TEMPERATURE, estimate[..., -1, :].reshape(top))
        next_tensordict.set(keys.PROPOSAL_USE_PREDICTED, rejected[..., -1, :].reshape(top))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("MeterCheck is stateful: append it to an env, it has no offline use")

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        return observation_spec
