"""The top-level package: what it exports, what importing it costs, the gymnasium ids."""

import subprocess
import sys

import pytest


def _run(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd="/"
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_importing_the_package_imports_neither_torch_nor_torchrl():
    loaded = _run(
        "import sys, torchrl_hvac; print('torch' in sys.modules, 'torchrl' in sys.modules)"
    )
    assert loaded == "False False"


def test_main_entry_points_are_top_level_names():
    import torchrl_hvac
    from torchrl_hvac.envs import Period, make_building
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.transforms import make_env

    assert torchrl_hvac.make_env is make_env
    assert torchrl_hvac.make_building is make_building
    assert torchrl_hvac.evaluate is evaluate
    assert torchrl_hvac.LearnedParts is LearnedParts
    assert torchrl_hvac.Period is Period
    assert {"make_env", "make_building", "evaluate"} <= set(dir(torchrl_hvac))
    with pytest.raises(AttributeError, match="has no attribute 'make_envs'"):
        torchrl_hvac.make_envs  # noqa: B018


def test_gymnasium_makes_the_ids_without_importing_the_package_first():
    shape = _run(
        "import gymnasium; "
        "env = gymnasium.make('torchrl_hvac:torchrl_hvac/FourZone-v0', period='august'); "
        "print(tuple(env.reset(seed=0)[0].shape))"
    )
    assert shape == "(15,)"
