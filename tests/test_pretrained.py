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


def test_unknown_preset_or_part_is_a_clear_error():
    with pytest.raises(ValueError, match=r"no pretrained weights for preset 'office'"):
        pretrained.load("office", "predictor")
    with pytest.raises(ValueError, match=r"part must be one of .*, got 'dqn'"):
        pretrained.load("four_zone", "dqn")


def test_weights_are_small_enough_to_ship():
    total = sum(p.stat().st_size for p in pretrained.Path(pretrained.__file__).parent.glob("*.pt"))
    assert total < 12 * 2**20
