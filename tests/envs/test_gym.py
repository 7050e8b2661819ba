"""The gymnasium adapter and its registered ids."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import torchrl_hvac  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("gym_id", ["torchrl_hvac/SingleZone-v0", "torchrl_hvac/FourZone-v0"])
def test_check_env(gym_id):
    env = gymnasium.make(gym_id, period="august")
    check_env(env.unwrapped, skip_render_check=True)


def test_steps_and_truncates_at_the_end_of_the_period():
    from torchrl_hvac.envs import Period

    env = gymnasium.make("torchrl_hvac/FourZone-v0", period=Period(start="08-01", days=1))
    obs, info = env.reset(seed=0)
    assert obs.shape == (2 + 4 + 2 + 3 + 3 + 1,)
    for _ in range(96):  # one step is one 15-minute control step
        obs, reward, terminated, truncated, info = env.step(np.ones(4, dtype=np.int64))
        assert reward <= 0 and not terminated
    assert truncated and info["kpi_minutes"][0] == 1440


def test_bad_action_shape():
    env = gymnasium.make("torchrl_hvac/FourZone-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must hold 4 airflow levels"):
        env.step(np.ones(3, dtype=np.int64))
