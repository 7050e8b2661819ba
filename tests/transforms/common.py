"""One test base for every transform, as TorchRL tests its own: check_env_specs on a single,
a serial and a parallel env, inside a Compose, and the outputs stored in a replay buffer."""

import pytest
import torch
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import Compose, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_hvac.envs import Period, make_building


def building(batch_size=(), step_minutes=15):
    return make_building(
        "four_zone",
        batch_size=batch_size,
        period=Period(start="08-01", days=1),
        seed=0,
        step_minutes=step_minutes,
    )


#: Every contract test runs on the per-minute env and on the control-step env.
STEPS = pytest.mark.parametrize("step_minutes", [1, 15])
#: For the checks too slow to run twice by default (a ParallelEnv spawns two workers, about
#: 8 s on 2 cores): the default run checks the control-step env, ``pytest -m slow`` the
#: per-minute one too.
CONTROL_STEPS_FIRST = pytest.mark.parametrize(
    "step_minutes", [pytest.param(1, marks=pytest.mark.slow), 15]
)


class TransformContract:
    """Subclasses define ``make_transform()`` returning a fresh transform (or list of them)."""

    def make_transform(self):
        raise NotImplementedError

    def _compose(self):
        made = self.make_transform()
        return Compose(*made) if isinstance(made, list) else Compose(made)

    @STEPS
    def test_single_env(self, step_minutes):
        check_env_specs(TransformedEnv(building((), step_minutes), self._compose()), seed=0)

    @STEPS
    def test_batched_env(self, step_minutes):
        check_env_specs(TransformedEnv(building((4,), step_minutes), self._compose()), seed=0)

    @STEPS
    def test_serial_env(self, step_minutes):
        env = SerialEnv(2, lambda: TransformedEnv(building((), step_minutes), self._compose()))
        check_env_specs(env, seed=0)

    @CONTROL_STEPS_FIRST
    def test_parallel_env(self, step_minutes):
        env = ParallelEnv(2, _Maker(type(self), step_minutes), mp_start_method="spawn")
        try:
            check_env_specs(env, seed=0)
        finally:
            env.close()

    @STEPS
    def test_transform_outside_a_serial_env(self, step_minutes):
        env = TransformedEnv(SerialEnv(2, lambda: building((), step_minutes)), self._compose())
        check_env_specs(env, seed=0)

    @STEPS
    def test_rollout_fits_a_replay_buffer(self, step_minutes):
        env = TransformedEnv(building((2,), step_minutes), self._compose())
        td = env.rollout(5)
        buffer = ReplayBuffer(storage=LazyTensorStorage(100), batch_size=4)
        buffer.extend(td.reshape(-1))
        sample = buffer.sample()
        assert sample.batch_size == torch.Size([4])
        assert set(td.keys(True, True)) == set(sample.keys(True, True))


class _Maker:
    """Picklable env factory for ParallelEnv workers."""

    def __init__(self, test_class, step_minutes):
        self.test_class, self.step_minutes = test_class, step_minutes

    def __call__(self):
        return TransformedEnv(building((), self.step_minutes), self.test_class()._compose())
