"""The console script, run as a user would."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import torchrl_hvac
from torchrl_hvac.cli import main


def test_version_and_help(capsys):
    out = subprocess.run(
        [sys.executable, "-m", "torchrl_hvac.cli", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and torchrl_hvac.__version__ in out.stdout
    assert main([]) == 2
    assert "demo" in capsys.readouterr().out


def test_demo_prints_kpis_and_writes_the_figure(tmp_path, capsys):
    assert main(["demo", "--days", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "θ zone 4 %" in out and "onoff, no faults" in out and "ftf, IID faults" in out
    figure = tmp_path / "four_zone_dqn_vs_ftf.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_preset_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    assert main(["demo", "--preset", "office", "--out", str(tmp_path)]) == 2
    assert "unknown building preset 'office'" in capsys.readouterr().err


def test_bad_setpoints_are_a_clear_error(tmp_path, capsys):
    args = ["train-dqn", "--preset", "single_zone", "--out", str(tmp_path)]
    assert main([*args, "--setpoints", "20,warm"]) == 2
    assert "--setpoints must be comma-separated temperatures in °C, got '20,warm'" in (
        capsys.readouterr().err
    )
    assert main([*args, "--setpoints", "20,23", "--airflow-levels", "5"]) == 2
    assert "leave airflow_levels at 2, got 5" in capsys.readouterr().err
    assert main([*args, "--control-step-minutes", "-60"]) == 2
    assert "control_step_minutes must be a positive whole number of minutes" in (
        capsys.readouterr().err
    )
    assert main([*args, "--setpoints", "20,23", "--setpoint-deadband", "-0.2"]) == 2
    assert "setpoint_deadband_c must be a finite number of kelvin >= 0" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(
    ("faults", "x", "expected"),
    [
        ("iid", "0,-1", "x=-1 of the 'iid' faults: fault probability must be in [0, 1]"),
        ("iid", "1.5", "x=1.5 of the 'iid' faults: fault probability must be in [0, 1]"),
        ("continuous", "2.5", "x=2.5 of the 'continuous' faults: fault duration must be a"),
        ("ramp", "-120", "x=-120 of the 'ramp' faults: fault duration must be a"),
    ],
)
def test_evaluate_refuses_an_x_its_faults_do_not_take(faults, x, expected, capsys):
    # before, a negative x ran fault-free and 2.5 minutes ran as 2, without a word
    args = ["evaluate", "--controller", "onoff", "--preset", "single_zone", "--days", "1"]
    assert main([*args, "--faults", faults, "--x", x]) == 2
    assert expected in capsys.readouterr().err


def test_collect_train_predictor_train_selector_chain(tmp_path, capsys):
    import json

    data, evaluation = tmp_path / "train.pt", tmp_path / "aug.pt"
    assert main(["collect", "--preset", "single_zone", "--days", "1", "--out", str(data)]) == 0
    assert (
        main(
            [
                "collect",
                "--preset",
                "single_zone",
                "--days",
                "1",
                "--start",
                "08-01",
                "--seed",
                "1",
                "--out",
                str(evaluation),
            ]
        )
        == 0
    )
    predictor = tmp_path / "predictor.pt"
    assert (
        main(
            [
                "train-predictor",
                "--data",
                str(data),
                "--epochs",
                "1",
                "--out",
                str(predictor),
                "--metrics",
                str(tmp_path / "predictor.json"),
            ]
        )
        == 0
    )
    selector_metrics = tmp_path / "selector.json"
    assert (
        main(
            [
                "train-selector",
                "--data",
                str(data),
                "--predictor",
                str(predictor),
                "--eval-data",
                str(evaluation),
                "--epochs",
                "1",
                "--out",
                str(tmp_path / "selector.pt"),
                "--metrics",
                str(selector_metrics),
            ]
        )
        == 0
    )
    metrics = json.loads(selector_metrics.read_text())
    assert set(metrics["eval"]) == {"iid_p0.3", "continuous_p0.1_d5"}
    assert len(metrics["eval"]["iid_p0.3"]["closer_pick"]) == 1 and metrics["epochs"] == 1
    assert "closer pick" in capsys.readouterr().out
    # each trainer logs beside its checkpoint, none in the working directory
    for name in ("predictor", "selector"):
        assert list((tmp_path / f"{name}_logs").rglob("*.csv")), name
    assert not (tmp_path / "logs").exists()


def test_train_selector_bad_inputs_are_clear_errors(tmp_path, capsys):
    data = tmp_path / "train.pt"
    assert main(["collect", "--preset", "four_zone", "--days", "1", "--out", str(data)]) == 0
    assert main(["train-selector", "--data", str(data), "--eval-data", str(data)]) == 2
    assert "give --predictor too" in capsys.readouterr().err
    from torchrl_hvac import pretrained

    single = str(pretrained.Path(pretrained.__file__).parent / "single_zone_predictor.pt")
    assert main(["train-selector", "--data", str(data), "--predictor", single]) == 2
    assert "made for n_zones=1, expected n_zones=4" in capsys.readouterr().err


def test_evaluate_cli_with_the_shipped_weights(tmp_path, capsys):
    import json

    out = tmp_path / "cell.json"
    assert (
        main(
            [
                "evaluate",
                "--controller",
                "ftf",
                "--preset",
                "single_zone",
                "--x",
                "0.3",
                "--days",
                "1",
                "--replicas",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "ftf on single_zone, iid x=0.3: θ per zone (%)" in capsys.readouterr().out
    result = json.loads(out.read_text())["result"]
    assert len(result["per_replica"]["cost"]) == 2
    assert main(["evaluate", "--controller", "pid", "--days", "1"]) == 2
    assert "unknown controller 'pid'" in capsys.readouterr().err
    # --reanchor reaches the closed loop: with a margin, what the DQN reads while a zone runs
    # free is moved off the estimate, so it is further from the truth. Without --reanchor the
    # shipped pair's own rule runs, and it has a margin (tests/evaluation/test_pair_rule.py).
    base = ["evaluate", "--controller", "ftf", "--preset", "single_zone", "--x", "0.3"]
    margin = [*base, "--days", "1", "--replicas", "2", "--out", str(out), "--reanchor"]
    rmse = {}
    for rule in ("margin_k=None", "margin_k=0.5,margin_max_k=0.5"):
        assert main([*margin, rule]) == 0
        rmse[rule] = json.loads(out.read_text())["result"]["estimator"]["estimate_rmse"][0]
    assert rmse["margin_k=0.5,margin_max_k=0.5"] > rmse["margin_k=None"] + 0.05
    assert result["estimator"]["estimate_rmse"][0] > rmse["margin_k=None"] + 0.005
    assert main([*margin, "margin=1"]) == 2
    assert "a re-anchoring rule is 'field=value,...'" in capsys.readouterr().err


def test_train_mal_writes_a_predictor_checkpoint(tmp_path, capsys):
    import json

    from torchrl_hvac.modules import load_checkpoint

    data = tmp_path / "train.pt"
    assert main(["collect", "--preset", "single_zone", "--days", "1", "--out", str(data)]) == 0
    out, metrics = tmp_path / "mal.pt", tmp_path / "mal.json"
    argv = [
        "train-mal",
        "--data",
        str(data),
        "--out",
        str(out),
        "--metrics",
        str(metrics),
        "--strategy",
        "ru",
        "--samples",
        "300",
        "--iterations",
        "3",
        "--final-epochs",
        "2",
        "--eval-data",
        str(data),
    ]
    assert main(argv) == 0
    net, meta = load_checkpoint(out, n_zones=1, kind="predictor")
    assert meta["strategy"] == "ru"
    saved = json.loads(metrics.read_text())
    assert saved["windows"] == 300 and saved["stages"] == ["ru", "finetune"]
    assert len(saved["eval/rmse_clean"]) == 1
    assert main(["train-mal", "--data", str(data), "--strategy", "both"]) == 2
    assert "unknown strategy 'both'" in capsys.readouterr().err
    assert main(["train-mal", "--data", str(data), "--samples", "99999"]) == 2


def _interrupt_after_first_cell(tmp_path, *cells_flag):
    """Runs a 4-cell evaluate grid in a subprocess, sends Ctrl-C (SIGINT) once a cell record
    lands (in ``--cells``, or in the scratch folder under the command's TMPDIR), and returns
    ``(returncode, stderr)``."""
    import os
    import signal
    import time

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    command = [
        sys.executable,
        "-m",
        "torchrl_hvac.cli",
        "evaluate",
        "--controller",
        "onoff",
        "--preset",
        "single_zone",
        "--x",
        "0,0.2,0.4,0.6",
        "--days",
        "4",
        "--replicas",
        "1",
        "--workers",
        "1",
        *cells_flag,
    ]
    # A shell's background job (make test run with `&`) inherits SIGINT ignored, and Python
    # then leaves it ignored: give the command the default a terminal user has.
    process = subprocess.Popen(
        command,
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(scratch)},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if [p for p in tmp_path.rglob("*.json") if not p.name.startswith(".")]:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.kill(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=120)
    return process.returncode, err


def test_ctrl_c_during_a_sweep_is_one_line_saying_what_is_kept(tmp_path):
    cells = tmp_path / "cells"
    code, err = _interrupt_after_first_cell(tmp_path, "--cells", str(cells))
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 130 and "Traceback" not in err, err
    # without a terminal each finished cell is a progress line; then the one line of Ctrl-C
    assert all(line.startswith("evaluate: ") and " cells, " in line for line in lines[:-1]), err
    lines = lines[-1:]
    finished = len(list(cells.glob("*.json")))
    assert 1 <= finished < 4
    assert lines[0] == (
        f"torchrl-hvac evaluate: interrupted: {finished} of 4 finished, kept in {str(cells)!r}; "
        "the same command resumes from there"
    )


@pytest.mark.slow
def test_ctrl_c_without_cells_says_nothing_is_kept(tmp_path):
    code, err = _interrupt_after_first_cell(tmp_path)
    assert code == 130 and "Traceback" not in err, err
    assert err.strip().endswith(
        "without --cells nothing is kept: give --cells DIR so that a rerun resumes"
    ), err


#: CLI flags named like a field of a config their command builds that do not take its default,
#: and why: the CLI spells "unset" as '' where the config says None.
NOT_FROM_A_CONFIG = {
    ("train-dqn", "init_qnet"): "'' for None",
    ("train-dqn", "ray_address"): "'' for None",
    ("train-dqn", "cost_weight"): "0 for None (the building's)",
    ("train-dqn", "violation_weight"): "0 for None (the building's)",
    ("train-dqn", "setpoints"): "a comma list for the tuple, '' for ()",
    ("train-dqn", "eps_frames"): "0 for half of --frames",
    ("train-dqn", "control_step_minutes"): "0 for None (the building's)",
    ("train-dqn", "setpoint_deadband"): "0 for None (the building's)",
    ("pretrain", "seed"): "one seed for both trainers and the data",
}


def test_every_cli_default_comes_from_the_library_config_it_sets():
    import dataclasses

    from torchrl_hvac import cli, configs

    parser = cli.build_parser()
    for name, (settings_type, _) in cli.COMMANDS.items():
        parsed = vars(parser.parse_args([name]))
        used = {f.metadata.get("config") for f in dataclasses.fields(settings_type)} - {None}
        for f in dataclasses.fields(settings_type):
            config = f.metadata.get("config")
            if config is None:
                clash = [c.__name__ for c in used if f.name in c.__dataclass_fields__]
                assert not clash or (name, f.name) in NOT_FROM_A_CONFIG, (name, f.name, clash)
                continue
            assert config.__module__ == configs.__name__
            library = getattr(config(), f.metadata["name"])
            assert parsed[f.name] == library, (name, f.name, parsed[f.name], library)
    # the two drifts the issue found
    assert parsed_default("train-dqn", "num_collectors") == configs.DQNConfig().num_collectors
    for command in ("train-dqn", "evaluate", "reproduce"):
        assert parsed_default(command, "ray_address") == ""  # one name: --ray-address


def parsed_default(command, flag):
    from torchrl_hvac.cli import build_parser

    return getattr(build_parser().parse_args([command]), flag)


def test_pretrain_will_not_overwrite_the_shipped_weights_unasked(tmp_path, capsys):
    from torchrl_hvac.trainers.pretrain import SHIPPED

    assert main(["pretrain", "--out", str(SHIPPED), "--days", "1"]) == 2
    assert "holds the package's shipped weights" in capsys.readouterr().err
    assert parsed_default("pretrain", "out").parts[0] == "runs"


def test_pretrain_refuses_attacks_for_the_open_loop_pair(tmp_path, capsys):
    assert main(["pretrain", "--out", str(tmp_path), "--open-loop", "--attacks"]) == 2
    assert "trains the closed-loop selector on attacks" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_pretrain_refuses_the_newest_row_as_the_open_loop_predictors_reference(tmp_path):
    from torchrl_hvac.trainers.pretrain import pretrain

    with pytest.raises(ValueError, match="reference='last' is for the closed-loop pair"):
        pretrain("single_zone", tmp_path, closed_loop=False, reference="last")
    with pytest.raises(ValueError, match="reference must be one of"):
        pretrain("single_zone", tmp_path, reference="newest")
    assert not any(tmp_path.iterdir())


def test_pretrain_refuses_training_days_in_the_measurement_week_or_spread_onoff(tmp_path, capsys):
    assert main(["pretrain", "--out", str(tmp_path), "--start", "07-28"]) == 2
    assert "run into the measurement week 08-01 + 7 days (day 1 of it)" in capsys.readouterr().err
    argv = ["pretrain", "--out", str(tmp_path), "--start", "06-01", "--every", "7"]
    assert main(argv) == 2
    assert "needs a policy mix" in capsys.readouterr().err
    assert main([*argv, "--every", "0", "--policies", "onoff:8"]) == 2
    assert "every must be a positive number of days, got 0" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_pretrain_refuses_negative_free_run_steps_before_collecting(tmp_path, capsys):
    assert main(["pretrain", "--out", str(tmp_path), "--free-run-steps", "-1"]) == 2
    assert "steps >= 0" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_recorded_command_quotes_its_empty_values_so_it_reruns():
    import shlex

    from torchrl_hvac import cli

    line = cli._command_line("pretrain", cli.PretrainSettings(), always=["weather", "seed"])
    assert "--weather '' --seed 0" in line
    args = cli.build_parser().parse_args(shlex.split(line)[1:])
    assert args.weather == "" and args.seed == 0


def _stderr_on_a_terminal(*args):
    """A command's stderr when it is a terminal (a pseudo-terminal), as a user sees it."""
    import fcntl
    import os
    import pty
    import struct
    import termios

    leader, follower = pty.openpty()
    # a terminal 100 columns wide (a fresh pseudo-terminal has 0, where tqdm draws nothing)
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    process = subprocess.Popen(
        [sys.executable, "-m", "torchrl_hvac.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=follower,
    )
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the command ended and closed the terminal
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(leader)
    assert process.wait(timeout=120) == 0
    return b"".join(chunks).decode(errors="replace")


def test_a_one_cell_evaluate_shows_a_bar_on_a_terminal_and_none_when_quiet_or_piped():
    cell = [
        "evaluate",
        "--controller",
        "onoff",
        "--preset",
        "single_zone",
        "--days",
        "1",
        "--replicas",
        "1",
    ]
    assert "onoff on single_zone" in _stderr_on_a_terminal(*cell)
    assert "onoff on single_zone" not in _stderr_on_a_terminal(*cell, "--quiet")
    piped = subprocess.run(
        [sys.executable, "-m", "torchrl_hvac.cli", *cell],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "onoff on single_zone" not in piped.stderr and "θ per zone" in piped.stdout


def test_ctrl_c_while_the_command_is_still_starting_is_one_line_too():
    """Ctrl-C during torch's import (the first seconds of any command) prints no traceback."""
    import os
    import signal
    import time

    process = subprocess.Popen(
        [sys.executable, "-m", "torchrl_hvac.cli", "evaluate", "--days", "1"],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(0.5)  # argparse is done (0.2 s), torch is importing
    assert process.poll() is None
    os.kill(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=120)
    # A shell reads both as status 130. The exit by the signal is CPython's own: when the
    # KeyboardInterrupt went through code the interpreter ran for an extension during
    # torch's import, it sets _Py_UnhandledKeyboardInterrupt and ends by SIGINT after main
    # returned 130 (8 of 40 Ctrl-Cs at 0.3-1.9 s did, each after the one line).
    assert process.returncode in (130, -signal.SIGINT), process.returncode
    assert err.strip() == "torchrl-hvac evaluate: interrupted", err


def test_bound_prints_and_writes_the_least_cost(tmp_path, capsys):
    import json

    out = tmp_path / "bound.json"
    argv = ["bound", "--preset", "single_zone", "--days", "1", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    saved = json.loads(out.read_text())
    assert f"bound {saved['cost']:.2f} $" in printed and 1.0 < saved["cost"] < 3.0
    uneven = ["bound", "--preset", "single_zone", "--days", "1", "--hold-minutes", "7"]
    assert main(uneven) == 2
    assert "hold_minutes must be a positive divisor" in capsys.readouterr().err


def test_help_shows_no_empty_default_and_no_path_of_this_machine(capsys):
    from pathlib import Path

    import pytest

    from torchrl_hvac.cli import COMMANDS

    package = str(Path(torchrl_hvac.__file__).resolve().parent.parent)
    for name in COMMANDS:
        with pytest.raises(SystemExit):
            main([name, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "(default: )" not in text, name
        assert package not in text, name


def test_evaluate_prints_the_bound_beside_its_tracked_plan(capsys):
    argv = ["evaluate", "--controller", "bound", "--preset", "single_zone", "--days", "1"]
    assert main([*argv, "--x", "0", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "(the bound's plan tracked every minute)" in printed
    assert "  bound $" in printed and "held per control step: cost $" in printed
    assert main([*argv, "--mpc-forecast", "oracle"]) == 2
    assert "--mpc-forecast must be one of ('perfect', 'persistence')" in capsys.readouterr().err


def test_evaluate_takes_a_q_network_trained_with_other_features_and_levels(tmp_path, capsys):
    from torchrl_hvac.modules import QNet, QNetConfig, save_checkpoint

    path = tmp_path / "qnet.pt"
    save_checkpoint(path, QNet(QNetConfig(n_observations=13, n_actions=5, features="tariff")))
    argv = ["evaluate", "--controller", "dqn", "--preset", "single_zone", "--days", "1"]
    assert main([*argv, "--x", "0", "--qnet", str(path), "--replicas", "1", "--quiet"]) == 0
    assert capsys.readouterr().out.startswith("dqn on single_zone, iid x=0: θ per zone (%)")


def test_train_dqn_recipe_tuned_fills_the_flags_left_at_their_defaults(capsys):
    from torchrl_hvac import cli, configs

    def settings(*flags):
        args = cli.build_parser().parse_args(["train-dqn", *flags])
        return cli.settings_from_args(cli.TrainDQNSettings, args)

    paper = settings("--preset", "four_zone")
    assert cli.with_recipe(paper) == paper  # the default recipe is the paper's: no change
    tuned = cli.with_recipe(settings("--preset", "four_zone", "--recipe", "tuned"))
    recipe = configs.dqn_recipe("four_zone", "rc")
    assert (tuned.airflow_levels, tuned.features, tuned.factored) == (5, "mass", True)
    assert (tuned.frames, tuned.seed) == (recipe["total_frames"], recipe["seed"]) == (400_128, 2)
    assert (tuned.cost_weight, tuned.reward_offset) == (3e-3, 4.5e-4)
    assert (tuned.eps_frames, tuned.value_shaping) == (100_000, True)
    # A flag given beside the recipe wins; elsewhere than RC the recipe has no RC frames, no
    # walls' estimate and no shaping (both need an RC model), and epsilon anneals over half.
    flags = ("--preset", "single_zone", "--recipe", "tuned", "--seed", "7", "--backend", "fmu")
    mine = cli.with_recipe(settings(*flags))
    assert (mine.seed, mine.frames, mine.reward_offset) == (7, paper.frames, 2.4e-4)
    assert (mine.features, mine.value_shaping, mine.eps_frames) == ("tariff", False, 0)
    # Given, a flag wins even at its default value: seed 0 is asked for, not the recipe's 2.
    flags = ("--preset", "single_zone", "--recipe", "tuned", "--seed", "0", "--dueling")
    mine = cli.with_recipe(settings(*flags))
    assert (mine.seed, mine.dueling, mine.airflow_levels) == (0, True, 5)
    assert mine.given == {"preset", "recipe", "seed", "dueling"}
    # --no-X turns off a switch the recipe turns on: the former tariff recipe, from the CLI.
    flags = ("--preset", "single_zone", "--recipe", "tuned", "--features", "tariff")
    mine = cli.with_recipe(settings(*flags, "--no-value-shaping", "--eps-frames", "0"))
    assert (mine.features, mine.value_shaping, mine.eps_frames) == ("tariff", False, 0)
    assert not settings("--preset", "single_zone", "--dueling", "--no-dueling").dueling
    # Built in code, with nothing marked given, the flags at their defaults take the recipe's.
    assert cli.with_recipe(cli.TrainDQNSettings(preset="single_zone", recipe="tuned")).seed == 2
    # The Makefile's shipped weights are this recipe, not a copy of its flags.
    assert "--recipe tuned" in (Path(__file__).parents[1] / "Makefile").read_text()
    # A building the recipe was not tuned for is a clear error.
    assert main(["train-dqn", "--preset", "office.json", "--recipe", "tuned"]) == 2
    assert "the tuned DQN recipe is for the presets" in capsys.readouterr().err


def test_fit_meter_fits_a_pairs_meter_on_its_training_days_and_keeps_it(tmp_path, capsys):
    from torchrl_hvac.envs import make_building
    from torchrl_hvac.evaluation.pair_rule import pair_meter
    from torchrl_hvac.transforms import MeterModel

    report = {
        "preset": "single_zone",
        "backend": "rc",
        "train": {"start": "07-01", "days": 1, "seed": 0, "policies": "onoff"},
        "eval": {"start": "08-01", "days": 1, "seed": 1},
    }
    (tmp_path / "single_zone.json").write_text(json.dumps(report))
    argv = ["fit-meter", "--preset", "single_zone", "--models", str(tmp_path), "--quiet"]
    assert main(argv) == 0
    assert "RMS error train" in capsys.readouterr().out
    kept = json.loads((tmp_path / "single_zone.json").read_text())
    assert kept["train"] == report["train"]  # the rest of the report stays
    assert kept["meter"]["fitted_on"]["start"] == "07-01"
    assert kept["meter"]["error_w"]["held_out"] < 1.0  # W: the RC meter is linear
    model = pair_meter(tmp_path / "single_zone_selector.pt")
    nameplate = MeterModel.of(make_building("single_zone"))
    assert model.gain_kw == pytest.approx(nameplate.gain_kw, rel=1e-3)
    assert main(["fit-meter", "--preset", "four_zone", "--models", str(tmp_path)]) == 2
    assert "no report" in capsys.readouterr().err
