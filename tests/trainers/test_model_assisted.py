"""The model-assisted trainer: each stage on a tiny budget, the RU sign, the strategies."""

import dataclasses

import pytest
import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import (
    OnOffController,
    PredictorConfig,
    PredictorNet,
    load_checkpoint,
    save_checkpoint,
)
from torchrl_hvac.trainers.data import collect, windows
from torchrl_hvac.trainers.model_assisted import (
    STRATEGIES,
    MaskedTemperatureTasks,
    ModelAssistedConfig,
    ModelAssistedTrainer,
    redirected_step,
)
from torchrl_hvac.transforms import TemperaturePredictor, make_env

NETWORK = PredictorConfig(n_zones=2, k=5, hidden=(32, 32, 32, 32))


@pytest.fixture(scope="module")
def samples():
    env = make_building("four_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
    data = windows(collect(env, OnOffController(4), 600, progress=False), k=5)
    # Two zones keep the networks tiny: zones 0 and 1 of the four-zone building.
    histories = data.get(keys.HISTORY_STATES)
    two = torch.cat([histories[..., :3], histories[..., 5:6], histories[..., 6:8]], -1)
    data = data.select(keys.TRUE_TEMPERATURE).clone()
    data.set(keys.TRUE_TEMPERATURE, data.get(keys.TRUE_TEMPERATURE)[:, :2])
    data.set(keys.HISTORY_STATES, two)
    return data


def _config(**kwargs):
    budget = dict(
        network=NETWORK,
        ssl_samples=64,
        ssl_rounds=1,
        ssl_task_epochs=1,
        iterations=3,
        distill_steps=5,
        final_epochs=2,
        fault_p=0.0,
        progress=False,
    )
    return ModelAssistedConfig(**{**budget, **kwargs})


def _weights(net):
    return torch.cat([p.detach().flatten() for p in net.parameters()])


def test_each_stage_changes_the_weights(samples):
    trainer = ModelAssistedTrainer(samples, _config())
    for stage in (trainer.self_supervised, trainer.redirected_updating, trainer.distill):
        net = trainer.fresh_net()
        before = _weights(net)
        metrics = stage(net)
        assert not torch.equal(before, _weights(net)), stage.__name__
        assert all(len(v) > 0 for v in metrics.values())


def test_ssl_trains_the_shared_layers_of_the_predictor_itself(samples):
    trainer = ModelAssistedTrainer(samples, _config())
    net = trainer.fresh_net()
    shared, head = net.mlp[0].weight.clone(), net.mlp[-1].weight.clone()
    trainer.self_supervised(net)
    assert not torch.equal(shared, net.mlp[0].weight)
    assert torch.equal(head, net.mlp[-1].weight)  # the predictor's own head is not a task head


def test_masked_task_masks_only_its_step():
    net = PredictorNet(NETWORK)
    tasks = MaskedTemperatureTasks(net, shared_layers=3)
    history = torch.full((2, 5, 6), 22.0)
    masked = tasks.mask(history, 3)
    assert (masked[:, 3, 1:3] == -1.0).all() and (masked[:, 3, 3:] == 22.0).all()
    assert torch.equal(masked[:, [0, 1, 2, 4]], history[:, [0, 1, 2, 4]])
    assert len(tasks.heads) == 5 and tasks.trunk[0] is net.mlp[0]
    with pytest.raises(ValueError, match=r"task must be in \[0, 4\], got 5"):
        tasks(history, 5)


def test_masked_tasks_refuse_a_predictor_referenced_to_the_newest_row():
    from dataclasses import replace

    net = PredictorNet(replace(NETWORK, reference="last"))
    with pytest.raises(ValueError, match="reference the mask cannot hide"):
        MaskedTemperatureTasks(net)


@pytest.mark.parametrize("sign", [1, -1])
def test_redirected_step_moves_phi_toward_theta_for_plus_and_away_for_minus(sign):
    phi, theta = PredictorNet(NETWORK), PredictorNet(NETWORK)
    before = (_weights(theta) - _weights(phi)).norm()
    start = _weights(phi)
    redirected_step(phi, theta, 0.25, sign)
    after = (_weights(theta) - _weights(phi)).norm()
    torch.testing.assert_close(after, before * (1 - 0.25 * sign))
    torch.testing.assert_close(_weights(phi) - start, sign * 0.25 * (_weights(theta) - start))


def test_every_strategy_runs_through_one_trainer_deterministically(samples):
    trainer = ModelAssistedTrainer(samples, _config(seed=2))
    results = {s: trainer.train(s) for s in STRATEGIES}
    assert results["mal"].metrics["stages"] == ["ssl", "ru", "finetune"]
    assert results["labelled_only"].metrics["stages"] == ["finetune"]
    again = ModelAssistedTrainer(samples, _config(seed=2)).train("mal")
    assert torch.equal(_weights(again.net), _weights(results["mal"].net))
    assert not torch.equal(_weights(results["ssl"].net), _weights(results["labelled_only"].net))


def test_a_run_config_cannot_change_what_the_trainer_fixed(samples):
    trainer = ModelAssistedTrainer(samples, _config())
    with pytest.raises(ValueError, match=r"config changes \['validation_fraction'\]"):
        trainer.train("ssl", config=_config(validation_fraction=0.5))
    with pytest.raises(ValueError, match="unknown strategy 'both'"):
        trainer.train("both")


def test_paper_rates_keep_the_papers_values_and_override_cleanly():
    paper = ModelAssistedConfig.paper(network=NETWORK)
    assert (paper.outer_lr, paper.inner_lr, paper.distill_lr) == (1e-4, 1e-6, 1e-6)
    assert paper.finetune_epochs == 3 and paper.finetune_batches is None
    assert paper.distill_steps == paper.iterations == 20
    assert ModelAssistedConfig.paper(network=NETWORK, iterations=7).distill_steps == 7


@pytest.mark.parametrize(
    "field,value,message",
    [
        ("sign", 0, "sign must be"),
        ("shared_layers", 9, "shared_layers must be in"),
        ("finetune_batches", 0, "finetune_batches must be"),
        ("inner_lr", -1.0, "inner_lr"),
    ],
)
def test_bad_config_is_a_clear_error(field, value, message):
    with pytest.raises(ValueError, match=message):
        ModelAssistedConfig(network=NETWORK, **{field: value})


def test_divergence_is_a_clear_error(samples):
    config = _config(inner_lr=1e12, inner_clip_norm=None, outer_lr=1.0, iterations=4)
    with pytest.raises(RuntimeError, match="diverged"):
        ModelAssistedTrainer(samples, config).redirected_updating(PredictorNet(NETWORK))


def test_the_result_loads_into_the_temperature_predictor(tmp_path):
    env = make_building("four_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
    data = windows(collect(env, OnOffController(4), 400, progress=False))
    config = dataclasses.replace(
        _config(), network=PredictorConfig(n_zones=4, k=20, hidden=(32, 32, 32, 32))
    )
    result = ModelAssistedTrainer(data, config).train("mal")
    path = save_checkpoint(tmp_path / "mal.pt", result.net, {"strategy": "mal"})
    net, meta = load_checkpoint(path, n_zones=4, k=20, kind="predictor")
    assert meta["strategy"] == "mal"
    stacked = make_env(
        "four_zone", predictor=TemperaturePredictor(net), period=Period("08-01", 1), seed=0
    )
    out = stacked.rollout(3)
    predicted = out.get(("next", *keys.PROPOSAL_PREDICTED))
    assert predicted.shape == (3, 4) and predicted.isfinite().all()
