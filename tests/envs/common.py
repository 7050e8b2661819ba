"""Checks shared by the backend tests."""

import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.transforms import IIDFault, JointAction, make_env

DAY = Period("08-01", 1)


def stack_against_bare_building(backend, steps=16):
    """The fault-tolerant stack and the bare building, same seed, same joint action 5 (zones
    1 and 3 cooling): ``(stack rollout, bare rollout)``."""
    joint = torch.tensor(5)
    stack = make_env("four_zone", backend, faults=[IIDFault(0.3)], period=DAY, seed=0)
    bare = make_building("four_zone", backend, period=DAY, seed=0)
    try:
        ours = stack.rollout(steps, lambda td: td.set("action", joint))
        levels = JointAction(4).to_levels(joint)
        plain = bare.rollout(steps, lambda td: td.set("action", levels))
    finally:
        stack.close()
        bare.close()
    return ours, plain


def assert_faults_touch_only_the_faulty_readings(ours, plain):
    truth = ours["next", keys.TRUE_TEMPERATURE]
    assert torch.equal(truth, plain["next", keys.TRUE_TEMPERATURE])  # faults never touch it
    faulty = ours["next", keys.SENSOR_FAULT]
    reading = ours["next", keys.SENSOR_TEMPERATURE]
    assert torch.equal(reading[~faulty], truth[~faulty])  # a healthy sensor reads the truth
    assert (reading[faulty] != truth[faulty]).all()
    assert 0.15 < faulty.float().mean() < 0.45  # 64 readings at p = 0.3
