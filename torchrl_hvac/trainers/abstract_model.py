"""The paper's abstract model M: a crude per-zone ARX model that labels synthetic histories.

For each zone i, one minute ahead::

    T̂ᵢ(t+1) = αᵢ Tᵢ(t) + βᵢ ṁᵢ(t+1) + γᵢ T_out(t+1) + eᵢ(t+1)

with ṁ the airflow fraction that drives the zone from t to t + 1 (what row t + 1 of a history
carries), and e the running correction: the mean one-step residual ``T − (αT + βṁ + γT_out)``
over the last ``error_window`` minutes. (The paper writes e as the mean of ``T̂ − T``; added to
the forecast, only the observed-minus-modelled sign corrects the model's bias, so that is the
one we use.) α, β, γ come from least squares on the transitions inside labelled history windows.
There is deliberately no intercept, no solar and no coupling between zones: the model is crude
on purpose (the paper reports an RMSE of 0.832 K for its own).

:meth:`ARXModel.sample_histories` draws the first row of each history uniformly from
:class:`HistorySpace` (the paper's space H) and rolls M forward under random airflow, which gives
the model-assisted trainer an unlimited supply of labelled synthetic windows in exactly the
layout of :func:`~torchrl_hvac.trainers.data.windows`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_hvac import keys
from torchrl_hvac.configs import HistorySpace  # noqa: F401  (re-exported)


def _uniform(shape, low, high, generator) -> torch.Tensor:
    return low + (high - low) * torch.rand(shape, generator=generator)


class ARXModel:
    """Per-zone ARX model of the zone temperatures, fitted by least squares.

    Args:
        n_zones: zones modelled.

    Keyword Args:
        error_window: L_e, minutes of residuals averaged into the correction term e.
            Defaults to ``10``.
        max_step_k: transitions whose reading changes by more than this in one minute are left
            out of the fit (a sensor fault, not physics). Defaults to ``1.0``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.trainers.abstract_model import ARXModel
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.modules import OnOffController
        >>> from torchrl_hvac.trainers.data import collect, windows
        >>> env = make_building("four_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
        >>> model = ARXModel(4).fit(windows(collect(env, OnOffController(4), 600,
        ...                                          progress=False)))
        >>> bool((model.alpha > 0.9).all())
        True
        >>> model.sample_histories(8, k=20, generator=torch.Generator().manual_seed(0)).shape
        torch.Size([8])
    """

    def __init__(self, n_zones: int, *, error_window: int = 10, max_step_k: float = 1.0):
        if n_zones < 1 or error_window < 1 or not max_step_k > 0:
            raise ValueError(
                f"ARXModel needs n_zones >= 1, error_window >= 1 and max_step_k > 0, got "
                f"{n_zones}, {error_window}, {max_step_k}"
            )
        self.n_zones, self.error_window, self.max_step_k = n_zones, error_window, max_step_k
        self.alpha = self.beta = self.gamma = None
        self.error_samples: torch.Tensor | None = None

    @property
    def fitted(self) -> bool:
        """Whether :meth:`fit` has run."""
        return self.alpha is not None

    def _check_fitted(self) -> None:
        if not self.fitted:
            raise RuntimeError("the ARX model is not fitted: call fit(windows) first")

    def _split(self, rows: torch.Tensor):
        n = self.n_zones
        if rows.shape[-1] != 2 + 2 * n:
            raise ValueError(
                f"ARXModel(n_zones={n}) expects history rows of {2 + 2 * n} features, got "
                f"{rows.shape[-1]}"
            )
        return rows[..., 1 : 1 + n], rows[..., 1 + n : 2 + n], rows[..., 2 + n :]

    def step(self, temperature, airflow, outdoor, error=None) -> torch.Tensor:
        """T̂(t+1) ``[*B, n]`` from T(t), ṁ(t+1) ``[*B, n]``, T_out(t+1) ``[*B, 1]`` and e."""
        self._check_fitted()
        out = self.alpha * temperature + self.beta * airflow + self.gamma * outdoor
        return out if error is None else out + error

    def fit(self, samples: TensorDictBase) -> ARXModel:
        """Fits α, β, γ per zone on the minute-to-minute transitions inside history windows.

        Args:
            samples: windows ``[L]`` from :func:`~torchrl_hvac.trainers.data.windows`.

        Returns:
            The model itself.
        """
        histories = samples.get(keys.HISTORY_STATES)
        if histories.dim() != 3 or histories.shape[-2] < 2:
            raise ValueError(f"fit expects windows [L, k >= 2, F], got {tuple(histories.shape)}")
        temperature, outdoor, airflow = self._split(histories.double())
        now, nxt = temperature[:, :-1], temperature[:, 1:]
        keep = ((nxt - now).abs() <= self.max_step_k).all(-1)
        if int(keep.sum()) < 3:
            raise ValueError(
                f"only {int(keep.sum())} clean transitions to fit on: give more windows"
            )
        alpha, beta, gamma = [], [], []
        for i in range(self.n_zones):
            design = torch.stack(
                [now[..., i][keep], airflow[:, 1:, i][keep], outdoor[:, 1:, 0][keep]], -1
            )
            solution = torch.linalg.lstsq(design, nxt[..., i][keep].unsqueeze(-1)).solution
            alpha.append(solution[0, 0])
            beta.append(solution[1, 0])
            gamma.append(solution[2, 0])
        self.alpha, self.beta, self.gamma = (torch.stack(c).float() for c in (alpha, beta, gamma))
        # The correction term a synthetic history carries: running mean residuals seen in fit.
        residual = nxt.float() - self.step(
            now.float(), airflow[:, 1:].float(), outdoor[:, 1:].float()
        )
        residual = residual.masked_fill(~keep.unsqueeze(-1), 0.0)
        window = min(self.error_window, residual.shape[1])
        self.error_samples = residual[:, -window:].mean(1)[keep.all(-1)]
        if len(self.error_samples) == 0:
            self.error_samples = torch.zeros(1, self.n_zones)
        return self

    def rollout(
        self,
        first_temperature: torch.Tensor,
        airflow: torch.Tensor,
        outdoor: torch.Tensor,
        error: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Open-loop temperatures ``[*B, S + 1, n]`` from a first state and S inputs.

        Args:
            first_temperature: T(0) ``[*B, n]``.
            airflow: ṁ(1..S) ``[*B, S, n]``, fractions of the maximum.
            outdoor: T_out(1..S) ``[*B, S, 1]``.
            error: e ``[*B, n]``, held over the rollout; ``None`` is zero.
        """
        self._check_fitted()
        temperatures = [first_temperature]
        for s in range(airflow.shape[-2]):
            temperatures.append(
                self.step(temperatures[-1], airflow[..., s, :], outdoor[..., s, :], error)
            )
        return torch.stack(temperatures, -2)

    def sample_histories(
        self,
        batch: int,
        k: int = 20,
        *,
        space: HistorySpace | None = None,
        generator: torch.Generator | None = None,
    ) -> TensorDictBase:
        """Synthetic windows ``[batch]`` labelled by the model.

        The first row is drawn uniformly from ``space``; M then runs k steps under random
        airflow and a random-walk outdoor temperature: rows 1 … k − 1 complete the history and
        step k is the label. Each history carries one correction term e per zone, drawn from
        those seen in :meth:`fit`.

        Args:
            batch: number of windows.
            k: history length in minutes. Defaults to ``20``.

        Keyword Args:
            space: where the first rows come from. Defaults to :class:`HistorySpace` ``()``.
            generator: the random source. Defaults to a fresh unseeded one.

        Returns:
            ``("history","states")`` ``[batch, k, 2 + 2n]`` and ``("truth","zone_temperature")``
            ``[batch, n]``.
        """
        self._check_fitted()
        if batch < 1 or k < 1:
            raise ValueError(f"batch and k must be >= 1, got batch={batch}, k={k}")
        space = space if space is not None else HistorySpace()
        generator = generator if generator is not None else torch.Generator()
        n = self.n_zones
        levels = space.airflow_levels
        pick = torch.randint(levels, (batch, k + 1, n), generator=generator).float() / (levels - 1)
        switch = torch.rand(batch, k + 1, n, generator=generator) < space.switch_p
        airflow = [pick[:, 0]]
        for s in range(1, k + 1):
            airflow.append(torch.where(switch[:, s], pick[:, s], airflow[-1]))
        airflow = torch.stack(airflow, 1)
        low, high = space.outdoor_temperature_c
        steps = space.outdoor_step_k * torch.randn(batch, k + 1, 1, generator=generator)
        steps[:, 0] = _uniform((batch, 1), low, high, generator)
        outdoor = steps.cumsum(1).clamp(low, high)
        error = self.error_samples[
            torch.randint(len(self.error_samples), (batch,), generator=generator)
        ]
        first = _uniform((batch, n), *space.zone_temperature_c, generator)
        temperature = self.rollout(first, airflow[:, 1:], outdoor[:, 1:], error)
        hour = torch.remainder(
            _uniform((batch, 1), 0.0, 24.0, generator) + torch.arange(k) / 60.0, 24.0
        ).unsqueeze(-1)
        histories = torch.cat([hour, temperature[:, :k], outdoor[:, :k], airflow[:, :k]], -1)
        return TensorDict(
            {keys.HISTORY_STATES: histories, keys.TRUE_TEMPERATURE: temperature[:, k]},
            batch_size=[batch],
        )

    @torch.no_grad()
    def evaluate(self, trajectory: TensorDictBase, horizon: int = 20) -> dict[str, float]:
        """RMSE (K, over zones and minutes) of the model on a clean trajectory.

        Args:
            trajectory: ``[T + 1]`` from :func:`~torchrl_hvac.trainers.data.collect`.
            horizon: minutes of the open-loop test. Defaults to ``20``.

        Returns:
            ``one_step`` (each minute from the true last one, with the running correction),
            ``horizon`` (``horizon`` minutes open loop from each minute, correction frozen at
            the start: how synthetic histories are made) and ``free_run`` (the whole
            trajectory open loop from its first row, no correction).
        """
        self._check_fitted()
        truth = trajectory.get(keys.TRUE_TEMPERATURE).float()
        airflow = (trajectory.get(keys.AIRFLOW) / trajectory.get(keys.MAX_AIRFLOW)).float()
        outdoor = trajectory.get(keys.OUTDOOR_TEMPERATURE).float()
        steps = truth.shape[0] - 1
        if steps < horizon + self.error_window:
            raise ValueError(
                f"a trajectory of {steps} minutes is too short for horizon {horizon} and "
                f"error window {self.error_window}"
            )
        plain = self.step(truth[:-1], airflow[1:], outdoor[1:])  # T̂(t+1) without e
        residual = truth[1:] - plain
        kernel = torch.ones(self.error_window) / self.error_window
        running = torch.stack(
            [
                torch.nn.functional.conv1d(
                    residual[:, i].view(1, 1, -1), kernel.view(1, 1, -1)
                ).view(-1)
                for i in range(self.n_zones)
            ],
            -1,
        )  # running[j] = mean residual(j .. j + L_e − 1), known after minute j + L_e
        error = running[:-1]  # for the step into minute j + L_e + 1
        start = self.error_window
        one_step = (plain[start:] + error - truth[start + 1 :]).pow(2).mean().sqrt()
        starts = torch.arange(start, steps - horizon + 1)
        index = starts[:, None] + torch.arange(1, horizon + 1)[None, :]
        rolled = self.rollout(
            truth[starts], airflow[index], outdoor[index], running[starts - start]
        )[:, -1]
        horizon_rmse = (rolled - truth[starts + horizon]).pow(2).mean().sqrt()
        free = self.rollout(truth[0], airflow[1:], outdoor[1:])
        free_rmse = (free - truth).pow(2).mean().sqrt()
        return {
            "one_step": one_step.item(),
            "horizon": horizon_rmse.item(),
            "horizon_minutes": horizon,
            "free_run": free_rmse.item(),
        }
