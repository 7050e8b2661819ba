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
