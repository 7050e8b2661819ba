"""The console script, run as a user would."""

import subprocess
import sys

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
    assert "θ zone 4 %" in out and "onoff, no faults" in out
    figure = tmp_path / "four_zone_onoff.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_preset_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    assert main(["demo", "--preset", "office", "--out", str(tmp_path)]) == 2
    assert "unknown building preset 'office'" in capsys.readouterr().err
