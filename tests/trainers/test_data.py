"""Trajectories, the paper's windows, and the data file."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_hvac import keys
from torchrl_hvac.cli import main
from torchrl_hvac.trainers.data import load_data, save_data, windows, with_faults


def hand_trajectory(steps=6, n=1):
    t = torch.arange(steps + 1, dtype=torch.float32)
    return TensorDict(
        {
            keys.HOUR_OF_DAY: (t / 60.0)[:, None],
            keys.SENSOR_TEMPERATURE: (20.0 + t)[:, None].expand(-1, n),
            keys.TRUE_TEMPERATURE: (30.0 + t)[:, None].expand(-1, n),
            keys.OUTDOOR_TEMPERATURE: (40.0 + t)[:, None],
            keys.AIRFLOW: (t % 2)[:, None].expand(-1, n) * 0.5,
            keys.MAX_AIRFLOW: torch.full((steps + 1, n), 0.5),
            keys.SENSOR_FAULT: torch.zeros(steps + 1, n, dtype=torch.bool),
        },
        batch_size=[steps + 1],
    )


def test_windows_on_a_hand_made_trajectory():
    out = windows(hand_trajectory(), k=3, stride=2)
    assert out.shape == (3,)  # labels at rows 2, 4, 6
    history = out[keys.HISTORY_STATES]
    # The window of the label at row 2 holds rows -1 (back-filled from row 0), 0 and 1.
    expected_first = torch.tensor(
        [[24 - 1 / 60, 20.0, 40.0, 0.0], [0 / 60, 20.0, 40.0, 0.0], [1 / 60, 21.0, 41.0, 1.0]]
    )
    assert torch.allclose(history[0], expected_first)
    assert torch.allclose(history[2, :, 1], torch.tensor([23.0, 24.0, 25.0]))  # rows 3, 4, 5
    assert torch.equal(out[keys.TRUE_TEMPERATURE][:, 0], torch.tensor([32.0, 34.0, 36.0]))
    assert torch.equal(out[keys.SENSOR_TEMPERATURE][:, 0], torch.tensor([22.0, 24.0, 26.0]))


def test_windows_backfill_before_the_first_row():
    history = windows(hand_trajectory(), k=4, stride=1)[keys.HISTORY_STATES][0]
    # label at row 1: rows -3..0, i.e. row 0 repeated with the clock running back
    assert torch.allclose(history[:, 1], torch.tensor([20.0, 20.0, 20.0, 20.0]))
    assert torch.allclose(history[:, 0], torch.tensor([24 - 3 / 60, 24 - 2 / 60, 24 - 1 / 60, 0.0]))


def test_windows_rejects_bad_arguments():
    with pytest.raises(ValueError, match="positive integers"):
        windows(hand_trajectory(), k=0)
    with pytest.raises(ValueError, match="no sample at stride 10"):
        windows(hand_trajectory(), stride=10)


def test_collect_cli_writes_the_papers_5760_windows(tmp_path, capsys):
    out = tmp_path / "data.pt"
    assert main(["collect", "--preset", "four_zone", "--days", "8", "--out", str(out)]) == 0
    data, meta = load_data(out)
    assert data["windows"].shape == (5760,)
    assert data["windows"][keys.HISTORY_STATES].shape == (5760, 20, 10)
    assert data["trajectory"].shape == (11521,)
    assert meta["n_zones"] == 4 and meta["days"] == 8
    assert "5760 windows" in capsys.readouterr().out


def test_data_file_round_trip_and_bad_files(tmp_path):
    td = hand_trajectory()
    path = save_data(tmp_path / "x.pt", {"trajectory": td}, {"note": "hi"})
    data, meta = load_data(path)
    assert (data["trajectory"] == td).all() and meta == {"note": "hi"}
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="is not a torchrl-hvac data file"):
        load_data(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="does not exist"):
        load_data(tmp_path / "missing.pt")


def test_windows_fill_missing_readings_like_the_online_history():
    trajectory = hand_trajectory()
    readings = trajectory[keys.SENSOR_TEMPERATURE].clone()
    readings[3] = float("nan")
    trajectory[keys.SENSOR_TEMPERATURE] = readings
    history = windows(trajectory, k=3, stride=2)[keys.HISTORY_STATES]
    assert torch.equal(history[2, :, 1], torch.tensor([22.0, 24.0, 25.0]))  # row 3 holds row 2


def test_with_faults_runs_continuous_faults_over_time():
    from torchrl_hvac.transforms import ContinuousFault

    clean = hand_trajectory(steps=2000)
    faulty = with_faults(clean, ContinuousFault(0.05, 5), seed=1)
    fault = faulty[keys.SENSOR_FAULT][:, 0]
    changed = faulty[keys.SENSOR_TEMPERATURE] != clean[keys.SENSOR_TEMPERATURE]
    assert torch.equal(changed[:, 0], fault)
    assert torch.equal(faulty[keys.TRUE_TEMPERATURE], clean[keys.TRUE_TEMPERATURE])
    starts = (fault[1:] & ~fault[:-1]).nonzero().squeeze(-1) + 1
    ends = (~fault[1:] & fault[:-1]).nonzero().squeeze(-1) + 1
    runs = ends[: len(starts)] - starts[: len(ends)]
    assert len(runs) > 10 and (runs % 5 == 0).all()  # back-to-back faults join into longer runs
    assert torch.equal(
        with_faults(clean, ContinuousFault(0.05, 5), seed=1)[keys.SENSOR_FAULT],
        faulty[keys.SENSOR_FAULT],
    )
