"""Checks shared by the backend tests."""

import torch
from torchrl.envs import ParallelEnv

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import ConstantController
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


def assert_parallel_workers_equal_a_single_env(make, steps=5):
    """Two spawn ``ParallelEnv`` workers of ``make()`` and ``make()`` in this process, all at
    full airflow: every worker's truth, power and cost equal the single env's."""
    policy = ConstantController(1)
    env = ParallelEnv(2, make, mp_start_method="spawn")
    try:
        td = env.rollout(steps, policy)
    finally:
        env.close()
    single = make()
    try:
        alone = single.rollout(steps, policy)
    finally:
        single.close()
    assert td[keys.TRUE_TEMPERATURE].shape == (2, steps, single.n_zones)
    for worker in range(2):
        for key in (keys.TRUE_TEMPERATURE, keys.POWER, keys.KPI_COST):
            assert torch.equal(td[worker]["next", key], alone["next", key]), key
