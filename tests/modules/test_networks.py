"""PredictorNet shapes and checkpoints."""

import pytest
import torch

from torchrl_hvac.modules import PredictorConfig, PredictorNet, load_checkpoint, save_checkpoint


@pytest.mark.parametrize("n", [1, 4])
@pytest.mark.parametrize("k", [5, 20])
def test_shapes(n, k):
    net = PredictorNet(PredictorConfig(n_zones=n, k=k))
    assert net(torch.randn(7, k, 2 + 2 * n)).shape == (7, n)
    assert net(torch.randn(2, 3, k, 2 + 2 * n)).shape == (2, 3, n)
    linear = [m for m in net.mlp if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linear] == [512, 256, 256, 256, 256, n]
    assert linear[0].in_features == (2 + 2 * n) * k


def test_output_is_offset_by_t_ofs():
    net = PredictorNet(PredictorConfig(n_zones=2, k=5))
    for p in net.mlp.parameters():
        torch.nn.init.zeros_(p)
    assert torch.equal(net(torch.randn(3, 5, 6)), torch.full((3, 2), 22.0))


def test_wrong_history_shape_is_a_clear_error():
    net = PredictorNet(PredictorConfig(n_zones=4, k=20))
    with pytest.raises(ValueError, match=r"expects histories \[..., 20, 10\], got \(3, 20, 4\)"):
        net(torch.randn(3, 20, 4))


def test_checkpoint_round_trip_is_exact(tmp_path):
    net = PredictorNet(PredictorConfig(n_zones=4, k=20, hidden=(64, 32)))
    path = save_checkpoint(tmp_path / "p.pt", net, {"preset": "four_zone"})
    loaded, meta = load_checkpoint(path, n_zones=4, k=20)
    assert meta == {"preset": "four_zone"} and not loaded.training
    assert loaded.config == net.config
    for (name, a), (_, b) in zip(
        net.state_dict().items(), loaded.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name
    assert list(tmp_path.iterdir()) == [path]


def test_mismatched_or_foreign_checkpoint_raises(tmp_path):
    path = save_checkpoint(tmp_path / "p.pt", PredictorNet(PredictorConfig(n_zones=1, k=5)))
    with pytest.raises(ValueError, match=r"made for n_zones=1, expected n_zones=4"):
        load_checkpoint(path, n_zones=4)
    with pytest.raises(ValueError, match=r"made for k=5, expected k=20"):
        load_checkpoint(path, k=20)
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="is not a torchrl-hvac checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
