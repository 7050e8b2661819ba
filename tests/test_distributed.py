"""Sweeps and DQN collection on Ray, against a local Ray instance this module starts (loopback,
2 CPUs, shut down at the end), and the local engine's handling of the same failures."""

import json
import os
import signal
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential

from torchrl_hvac.cli import main
from torchrl_hvac.distributed import MissingExtraError, make_engine, ray_runtime
from torchrl_hvac.evaluation.sweep import SweepError, run_cached

ENGINES = ["local", pytest.param("ray", marks=pytest.mark.ray)]
SETTINGS = {"version": 1}


@pytest.fixture(scope="module")
def local_ray():
    pytest.importorskip("ray")
    with ray_runtime(num_cpus=2) as ray:
        yield ray
    assert not ray.is_initialized()


@pytest.fixture
def engine(request):
    """The engine under test, with the module's Ray instance running when it is Ray."""
    if request.param == "ray":
        request.getfixturevalue("local_ray")
    return request.param


def die_once(marker: str) -> dict:
    """Kills its own worker process the first time it runs, then succeeds."""
    if not os.path.exists(marker):
        Path(marker).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return {"settings": SETTINGS, "pid": os.getpid()}


def fail(message: str) -> dict:
    raise ValueError(message)


def succeed(value: int) -> dict:
    return {"settings": SETTINGS, "value": value}


@pytest.mark.parametrize("engine", ENGINES, indirect=True)
def test_a_task_killed_mid_way_is_retried_and_reported(tmp_path, capsys, engine):
    jobs = {"killed": (die_once, (str(tmp_path / "marker"),)), "fine": (succeed, (1,))}
    records = run_cached(jobs, tmp_path / "cells", SETTINGS, engine=engine, workers=2, retries=1)
    assert records["killed"]["attempts"] == 2
    assert records["fine"]["value"] == 1
    assert "killed failed" in capsys.readouterr().err
    saved = json.loads((tmp_path / "cells" / "killed.json").read_text())
    assert saved["attempts"] == 2 and saved["pid"] == records["killed"]["pid"]


@pytest.mark.parametrize("engine", ENGINES, indirect=True)
def test_failed_cells_are_reported_and_finished_ones_kept(tmp_path, engine):
    jobs = {"bad": (fail, ("no such building",)), "good": (succeed, (2,))}
    with pytest.raises(SweepError, match="bad: ValueError: no such building") as caught:
        run_cached(jobs, tmp_path, SETTINGS, engine=engine, workers=2, retries=1, progress=False)
    assert "rerun the same command" in str(caught.value)
    assert json.loads((tmp_path / "good.json").read_text())["value"] == 2
    assert not (tmp_path / "bad.json").exists()
    # the rerun runs only the missing job
    records = run_cached(
        {"bad": (succeed, (3,)), "good": (fail, ("must not run",))},
        tmp_path,
        SETTINGS,
        engine=engine,
        progress=False,
    )
    assert records["bad"]["value"] == 3 and records["good"]["value"] == 2


def test_without_a_terminal_each_finished_cell_is_a_line_with_the_time_left(tmp_path, capsys):
    jobs = {"a": (succeed, (1,)), "b": (succeed, (2,))}
    run_cached(jobs, tmp_path, SETTINGS, workers=1, desc="table")
    lines = capsys.readouterr().err.splitlines()  # pytest's stderr is not a terminal: no bar
    assert [line.split(",")[0] for line in lines] == ["table: 1/2 cells", "table: 2/2 cells"]
    assert lines[-1].endswith("~0 min left at this pace") and "min so far" in lines[0]
    run_cached(jobs, tmp_path, SETTINGS, workers=1, progress=False)  # all reused: no line
    assert capsys.readouterr().err == ""


def test_the_time_left_counts_only_the_cells_this_run_ran():
    import time

    from torchrl_hvac.evaluation.sweep import _progress_line

    # 10 cells, 4 reused from disk, 3 of the 6 to run done in 6 minutes: 6 minutes left
    line = _progress_line(7, 10, 6, time.perf_counter() - 360)
    assert line.startswith("7/10 cells, 6.0 min so far, ~6 min left")


@pytest.mark.slow
@pytest.mark.ray
def test_an_evaluation_grid_on_ray_equals_the_local_run(tmp_path, capsys, local_ray):
    argv = ["evaluate", "--controller", "onoff,dqn", "--preset", "single_zone", "--x", "0,0.3"]
    argv += ["--days", "1", "--replicas", "2", "--workers", "2"]
    cells = {}
    for engine in ("local", "ray"):
        out = tmp_path / f"{engine}.json"
        folder = tmp_path / f"{engine}-cells"
        assert main([*argv, "--engine", engine, "--cells", str(folder), "--out", str(out)]) == 0
        cells[engine] = json.loads(out.read_text())["cells"]
        assert len(list(folder.glob("*.json"))) == 4
    assert "dqn on single_zone, iid x=0.3: θ per zone (%)" in capsys.readouterr().out
    assert set(cells["ray"]) == {
        "single_zone-clean-onoff",
        "single_zone-clean-dqn",
        "single_zone-iid-0.3-onoff",
        "single_zone-iid-0.3-dqn",
    }
    assert cells["ray"] == cells["local"]
    assert cells["ray"]["single_zone-iid-0.3-onoff"]["theta"][0] > 0


@pytest.mark.slow
@pytest.mark.ray
def test_train_dqn_cli_collects_on_ray(tmp_path, capsys, local_ray):
    from torchrl_hvac.modules import load_checkpoint

    argv = ["train-dqn", "--preset", "single_zone", "--frames", "384", "--num-envs", "4"]
    argv += ["--collector", "ray", "--num-collectors", "2", "--eval-interval", "192"]
    argv += ["--eval-days", "1", "--logger", "none", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert "kept greedy policy" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["frames"] == 384 and len(metrics["eval"]) == 1
    _, meta = load_checkpoint(tmp_path / "qnet.pt", kind="qnet")
    assert meta["dqn"]["collector"] == "ray" and meta["dqn"]["num_collectors"] == 2


@pytest.mark.ray
def test_ray_collectors_act_with_the_learners_weights(tmp_path, local_ray):
    from torchrl_hvac.trainers.dqn import DQNConfig, make_dqn_trainer, qnet_of

    config = DQNConfig(
        preset="single_zone",
        num_envs=4,
        frames_per_batch=32,
        total_frames=10_000,
        init_random_frames=0,
        eps_init=0.0,
        eps_end=0.0,
        collector="ray",
        num_collectors=2,
        eval_interval=0,
        logger="none",
        progress=False,
        log_dir=tmp_path,
    )
    trainer = make_dqn_trainer(config)
    actor = trainer.loss_module.value_network
    last = [m for m in qnet_of(actor).modules() if isinstance(m, torch.nn.Linear)][-1]
    batches = iter(trainer.collector)
    try:
        for favoured in (0, 1, 0):
            with torch.no_grad():
                last.weight.zero_()
                last.bias.copy_(torch.tensor([1.0, -1.0]) * (1 if favoured == 0 else -1))
            weights = TensorDict.from_module(TensorDictSequential(actor, trainer.greedy_module))
            trainer.collector.update_policy_weights_(weights)
            actions = next(batches).get("action")
            assert (actions == favoured).all(), actions
    finally:
        trainer.collector.shutdown()


def test_without_ray_the_cli_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'torchrl-hvac\[ray\]'"):
        make_engine("ray")
    argv = ["evaluate", "--controller", "onoff", "--x", "0,0.1", "--days", "1", "--engine", "ray"]
    assert main(argv) == 2
    assert "pip install 'torchrl-hvac[ray]'" in capsys.readouterr().err
    argv = ["train-dqn", "--collector", "ray", "--frames", "64", "--num-envs", "2"]
    assert main(argv) == 2
    assert "pip install 'torchrl-hvac[ray]'" in capsys.readouterr().err
    assert main(["evaluate", "--engine", "spark"]) == 2
    assert "--engine must be one of ('local', 'ray')" in capsys.readouterr().err
