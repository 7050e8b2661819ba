"""JointAction."""

import pytest
import torch
from torchrl.envs import TransformedEnv

from torchrl_hvac import keys
from torchrl_hvac.transforms import JointAction

from .common import TransformContract, building


class TestJointActionContract(TransformContract):
    def make_transform(self):
        return JointAction(4, 2)


def test_round_trip_and_spec():
    joint = JointAction(4, 3)
    actions = torch.arange(81)
    levels = joint.to_levels(actions)
    assert levels.max() == 2 and torch.equal(joint.to_joint(levels), actions)
    env = TransformedEnv(building(), JointAction(4))
    assert env.action_spec.space.n == 16 and env.action_spec.shape == ()


def test_the_env_gets_the_per_zone_levels():
    env = TransformedEnv(building(), JointAction(4))
    td = env.reset().set(keys.ACTION, torch.tensor(5))  # zones 1 and 3 on
    out = env.step(td)
    assert out[keys.ACTION].item() == 5
    airflow = out["next", keys.AIRFLOW]
    assert (airflow[[0, 2]] > 0).all() and (airflow[[1, 3]] == 0).all()


def test_mismatched_env_is_a_clear_error():
    with pytest.raises(ValueError, match=r"JointAction\(3, 2\) does not fit"):
        _ = TransformedEnv(building(), JointAction(3)).action_spec


def test_a_shared_action_gives_every_zone_the_one_it_picks():
    shared = JointAction(4, 3, shared=True)
    levels = shared.to_levels(torch.tensor([0, 2, 1]))
    assert levels.tolist() == [[0] * 4, [2] * 4, [1] * 4]
    assert torch.equal(shared.to_joint(levels), torch.tensor([0, 2, 1]))
    env = TransformedEnv(building(), JointAction(4, shared=True))
    assert env.action_spec.space.n == 2 and env.action_spec.shape == ()
    out = env.step(env.reset().set(keys.ACTION, torch.tensor(1)))
    assert (out["next", keys.AIRFLOW] > 0).all()


def test_a_shared_action_refuses_levels_that_differ_and_a_non_bool():
    with pytest.raises(ValueError, match="these levels differ between zones"):
        JointAction(4, shared=True).to_joint(torch.tensor([1, 0, 1, 1]))
    with pytest.raises(ValueError, match="shared must be True or False, got 'yes'"):
        JointAction(4, shared="yes")
