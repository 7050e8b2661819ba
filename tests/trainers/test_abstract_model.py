"""ARXModel: least-squares fit, rollouts, synthetic histories, its own error measures."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController
from torchrl_hvac.trainers.abstract_model import ARXModel, HistorySpace
from torchrl_hvac.trainers.data import collect, windows

ALPHA, BETA, GAMMA = (
    torch.tensor([0.98, 0.95]),
    torch.tensor([-0.3, -0.1]),
    torch.tensor([0.02, 0.05]),
)


def _arx_windows(length=400, k=6, noise=0.0, seed=0):
    """Windows of an exact two-zone ARX process with random airflow and outdoor temperature."""
    g = torch.Generator().manual_seed(seed)
    airflow = (torch.rand(length, 2, generator=g) < 0.5).float()
    outdoor = 25 + 5 * torch.rand(length, 1, generator=g)
    temperature = [torch.tensor([22.0, 24.0])]
    for t in range(1, length):
        step = ALPHA * temperature[-1] + BETA * airflow[t] + GAMMA * outdoor[t]
        temperature.append(step + noise * torch.randn(2, generator=g))
    temperature = torch.stack(temperature)
    hour = (torch.arange(length, dtype=torch.float32) / 60.0).unsqueeze(-1)
    rows = torch.cat([hour, temperature, outdoor, airflow], -1)
    ends = torch.arange(k, length)
    histories = rows[ends[:, None] - k + torch.arange(k)[None, :]]
    return TensorDict(
        {keys.HISTORY_STATES: histories, keys.TRUE_TEMPERATURE: temperature[ends]},
        batch_size=[len(ends)],
    )


def test_fit_recovers_known_coefficients():
    model = ARXModel(2).fit(_arx_windows())
    torch.testing.assert_close(model.alpha, ALPHA, atol=1e-4, rtol=0)
    torch.testing.assert_close(model.beta, BETA, atol=1e-4, rtol=0)
    torch.testing.assert_close(model.gamma, GAMMA, atol=1e-4, rtol=0)


def test_fit_ignores_transitions_that_jump_like_a_fault():
    data = _arx_windows()
    histories = data.get(keys.HISTORY_STATES).clone()
    histories[::7, 3, 1] = 40.0  # a stuck-high reading in a seventh of the windows
    data.set(keys.HISTORY_STATES, histories)
    model = ARXModel(2).fit(data)
    torch.testing.assert_close(model.alpha, ALPHA, atol=1e-3, rtol=0)


def test_rollout_follows_the_equation_with_the_correction_term():
    model = ARXModel(2).fit(_arx_windows())
    airflow, outdoor = torch.ones(1, 3, 2), torch.full((1, 3, 1), 30.0)
    error = torch.tensor([[0.1, -0.2]])
    out = model.rollout(torch.tensor([[22.0, 23.0]]), airflow, outdoor, error)
    assert out.shape == (1, 4, 2)
    expected = model.alpha * out[0, 2] + model.beta + model.gamma * 30.0 + error[0]
    torch.testing.assert_close(out[0, 3], expected)


def test_sample_histories_stay_inside_the_space_and_have_the_window_layout():
    model = ARXModel(2).fit(_arx_windows())
    space = HistorySpace(
        zone_temperature_c=(20.0, 26.0), outdoor_temperature_c=(15.0, 35.0), airflow_levels=3
    )
    g = torch.Generator().manual_seed(0)
    samples = model.sample_histories(256, k=6, space=space, generator=g)
    histories = samples.get(keys.HISTORY_STATES)
    assert histories.shape == (256, 6, 6) and samples.get(keys.TRUE_TEMPERATURE).shape == (256, 2)
    first = histories[:, 0]
    assert ((first[:, 1:3] >= 20.0) & (first[:, 1:3] <= 26.0)).all()
    assert ((histories[..., 3] >= 15.0) & (histories[..., 3] <= 35.0)).all()
    assert set(histories[..., 4:].unique().tolist()) <= {0.0, 0.5, 1.0}
    assert ((histories[..., 0] >= 0) & (histories[..., 0] < 24)).all()
    minutes = torch.remainder(histories[:, 1:, 0] - histories[:, :-1, 0], 24.0) * 60
    torch.testing.assert_close(minutes, torch.ones_like(minutes), atol=1e-3, rtol=0)
    again = model.sample_histories(
        256, k=6, space=space, generator=torch.Generator().manual_seed(0)
    )
    assert torch.equal(again.get(keys.HISTORY_STATES), histories)


def test_the_label_is_one_more_model_step_from_the_last_row():
    model = ARXModel(2).fit(_arx_windows())
    model.error_samples = torch.zeros(1, 2)
    space = HistorySpace(switch_p=0.0, outdoor_step_k=0.0)
    samples = model.sample_histories(
        16, k=5, space=space, generator=torch.Generator().manual_seed(1)
    )
    last = samples.get(keys.HISTORY_STATES)[:, -1]
    expected = model.step(last[:, 1:3], last[:, 4:], last[:, 3:4])
    torch.testing.assert_close(samples.get(keys.TRUE_TEMPERATURE), expected)


def test_evaluate_on_a_building_reports_the_three_error_measures():
    env = make_building("four_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
    trajectory = collect(env, OnOffController(4), 720, progress=False)
    model = ARXModel(4).fit(windows(trajectory))
    errors = model.evaluate(trajectory, horizon=20)
    assert 0 < errors["one_step"] < errors["horizon"] < errors["free_run"]
    assert errors["one_step"] < 0.1


def test_unfitted_model_and_bad_inputs_are_clear_errors():
    with pytest.raises(RuntimeError, match="not fitted"):
        ARXModel(2).sample_histories(4)
    with pytest.raises(ValueError, match="expects history rows of 6 features, got 10"):
        ARXModel(2).fit(TensorDict({keys.HISTORY_STATES: torch.zeros(8, 5, 10)}, [8]))
    with pytest.raises(ValueError, match="low < high"):
        HistorySpace(zone_temperature_c=(30.0, 20.0))
    with pytest.raises(ValueError, match="n_zones >= 1"):
        ARXModel(0)
