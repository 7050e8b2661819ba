"""The shipped weights load, fit their presets and meet the measured quality they report."""

import pytest

from torchrl_hvac import pretrained
from torchrl_hvac.envs import Period
from torchrl_hvac.modules import PredictorNet, SelectorNet
from torchrl_hvac.transforms import IIDFault, make_env


@pytest.mark.parametrize("preset, n", [("single_zone", 1), ("four_zone", 4)])
def test_load_both_parts_and_run_them_in_make_env(preset, n):
    predictor = pretrained.load(preset, "predictor")
    selector = pretrained.load(preset, "selector")
    assert isinstance(predictor, PredictorNet) and isinstance(selector, SelectorNet)
    assert predictor.config.n_zones == selector.config.n_zones == n
    env = make_env(
        preset,
        faults=[IIDFault(0.3)],
        predictor=predictor,
        selector=selector,
        period=Period(start="08-01", days=1),
        seed=0,
    )
    td = env.rollout(8)["next"]
    error = (td["estimate", "zone_temperature"] - td["truth", "zone_temperature"]).abs()
    raw = (td["sensor", "zone_temperature"] - td["truth", "zone_temperature"]).abs()
    assert error.mean() < 0.5 and error.mean() < raw.mean()


def test_report_says_how_it_was_made():
    report = pretrained.report("four_zone")
    assert report["command"].startswith("torchrl-hvac pretrain --preset four_zone")
    assert len(report["predictor"]["rmse_clean"]) == 4
    assert {"iid_p0.3", "continuous_p0.1_d5"} <= set(report["selector"])


@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
def test_the_shipped_predictor_was_fine_tuned_on_its_free_runs(preset):
    """``make pretrained`` tunes the predictor on its own free runs and keeps the tuned
    weights only where they drift less on the held-out parts; the shipped ones did."""
    report = pretrained.report(preset)
    tuning = report["predictor"]["free_run_tuning"]
    assert tuning["best_step"] > 0 and tuning["tuned"] < 0.5 * tuning["untuned"]
    drift = report["dqn_week"]["predictor"]["free_run"]["one_zone"]["rmse"]
    assert set(drift) == {"15", "30", "60", "120"} and max(drift["120"]) < 0.6


@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
def test_the_shipped_dqn_is_the_tuned_recipe_trained_on_rc(preset):
    """What ``make pretrained-dqn`` trains and ``reproduce`` retrains when weights are missing:
    the checkpoint records its training config, which must be TUNED_DQN with RC_DQN on top."""
    from torchrl_hvac.configs import RC_DQN, TUNED_DQN
    from torchrl_hvac.modules import load_checkpoint

    path = pretrained.Path(pretrained.__file__).parent / f"{preset}_qnet.pt"
    qnet, meta = load_checkpoint(path, kind="qnet")
    trained = meta["dqn"]
    recipe = {**TUNED_DQN[preset], **RC_DQN[preset]}
    assert {key: trained[key] for key in recipe} == recipe
    assert (trained["backend"], trained["num_envs"], trained["init_qnet"]) == ("rc", 64, None)
    assert qnet.config.n_actions == 5 ** (1 if preset == "single_zone" else 4)


def test_unknown_preset_or_part_is_a_clear_error():
    with pytest.raises(ValueError, match=r"no pretrained weights for preset 'office'"):
        pretrained.load("office", "predictor")
    with pytest.raises(ValueError, match=r"part must be one of .*, got 'dqn'"):
        pretrained.load("four_zone", "dqn")


def test_weights_are_small_enough_to_ship():
    total = sum(p.stat().st_size for p in pretrained.Path(pretrained.__file__).parent.glob("*.pt"))
    assert total < 12 * 2**20


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
def test_the_shipped_weights_measure_what_their_report_says(preset):
    """Re-measures the shipped float16 weights on the report's own evaluation week (same
    period and seed): predictor RMSE and the closed loop's estimate RMSE and let-through
    match the numbers it records.

    Not to the last digit: the ON-OFF week is re-simulated, and a thermostat that switches a
    minute earlier changes the windows. The same code, re-measured in a fresh environment on
    2026-12-16 (same torch, torchrl and tensordict; the numpy, scipy and BLAS wheels are not
    pinned), gave a four-zone RMSE 3 % off the record (0.1185 against 0.1160 K) and selector
    shares within 0.003. Weights that are wrong, corrupt or for another preset miss by far
    more."""
    from torchrl_hvac.envs import make_building
    from torchrl_hvac.modules import OnOffController
    from torchrl_hvac.trainers.closed_loop import closed_loop_report
    from torchrl_hvac.trainers.data import collect, windows
    from torchrl_hvac.trainers.predictor import predictor_rmse

    report = pretrained.report(preset)
    week = report["eval"]
    period = Period(week["start"], week["days"])
    env = make_building(preset, period=period, seed=week["seed"], step_minutes=1)
    trajectory = collect(env, OnOffController(env.n_zones), period.minutes, progress=False)
    predictor, selector = pretrained.load(preset, "predictor"), pretrained.load(preset, "selector")
    rmse = predictor_rmse(predictor, windows(trajectory)).tolist()
    assert rmse == pytest.approx(report["predictor"]["rmse_clean"], rel=0.05)
    assert report["closed_loop"] and selector.config.closed_loop
    quality = closed_loop_report(
        selector=selector,
        predictor=predictor,
        trajectory=trajectory,
        k=predictor.config.k,
        seed=week["seed"],
    )
    for faults in ("clean", "iid_p0.3", "continuous_p0.1_d5"):
        got, expected = quality[faults], report["selector"][faults]
        assert got["let_through"] == pytest.approx(expected["let_through"], abs=0.005), faults
        rmse = got["estimate_rmse"]
        assert rmse == pytest.approx(expected["estimate_rmse"], rel=0.1, abs=0.01), faults
