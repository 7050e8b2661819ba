"""PredictorNet, SelectorNet and QNet shapes, references and checkpoints."""

import pytest
import torch

from torchrl_hvac.modules import (
    PredictorConfig,
    PredictorNet,
    QNet,
    QNetConfig,
    SelectorConfig,
    SelectorNet,
    load_checkpoint,
    save_checkpoint,
)
from torchrl_hvac.modules.networks import seeded


@pytest.mark.parametrize("n", [1, 4])
@pytest.mark.parametrize("k", [5, 20])
def test_shapes(n, k):
    net = PredictorNet(PredictorConfig(n_zones=n, k=k))
    assert net(torch.randn(7, k, 2 + 2 * n)).shape == (7, n)
    assert net(torch.randn(2, 3, k, 2 + 2 * n)).shape == (2, 3, n)
    linear = [m for m in net.mlp if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linear] == [512, 256, 256, 256, 256, n]
    assert linear[0].in_features == (2 + 2 * n) * k


def _zeroed(net):
    for p in net.mlp.parameters():
        torch.nn.init.zeros_(p)
    return net


def test_fixed_reference_offsets_the_output_by_t_ofs():
    net = _zeroed(PredictorNet(PredictorConfig(n_zones=2, k=5, reference="fixed")))
    assert torch.equal(net(torch.randn(3, 5, 6)), torch.full((3, 2), 22.0))


def test_median_reference_ignores_a_minority_of_faulty_readings():
    net = _zeroed(PredictorNet(PredictorConfig(n_zones=2, k=5)))
    history = torch.zeros(1, 5, 6)
    history[0, :, 1] = torch.tensor([21.0, 21.2, 40.0, 21.1, 10.0])
    history[0, :, 2] = 25.0
    assert torch.equal(net(history), torch.tensor([[21.1, 25.0]]))


def test_last_reference_makes_an_untrained_correction_persistence_near_the_median():
    net = _zeroed(PredictorNet(PredictorConfig(n_zones=2, k=5, reference="last")))
    history = torch.zeros(1, 5, 6)
    history[0, :, 1] = torch.tensor([21.0, 21.2, 21.4, 21.6, 21.8])  # 0.4 K over the median
    history[0, :, 2] = torch.tensor([23.0, 23.0, 23.0, 23.0, 30.0])  # a fault let in, 7 K off
    # the newest row where it is near the window's median, held 0.5 K from it where it is not
    assert torch.allclose(net(history), torch.tensor([[21.8, 23.5]]))


def test_an_unknown_reference_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"reference must be one of \('median', 'fixed', 'last'\)"):
        PredictorConfig(reference="newest")


def test_one_wild_reading_cannot_swamp_the_first_layer():
    net = PredictorNet(PredictorConfig(n_zones=1, k=5))
    history = torch.full((2, 5, 4), 22.0)
    history[0, 2, 1], history[1, 2, 1] = 32.0, 1000.0  # both beyond the ±3 K clip
    out = net(history)
    assert torch.equal(out[0], out[1])


@pytest.mark.parametrize("n", [1, 4])
@pytest.mark.parametrize("k", [5, 20])
def test_selector_shapes(n, k):
    net = SelectorNet(SelectorConfig(n_zones=n, k=k))
    history, proposal = torch.randn(7, k, 2 + 2 * n) + 22, torch.randn(7, n) + 22
    assert net(history, proposal, proposal).shape == (7, n, 2)
    assert net(history[:2], proposal[:2], proposal[:2] + 1).shape == (2, n, 2)
    convs = [m for m in net.conv if isinstance(m, torch.nn.Conv1d)]
    assert [(m.in_channels, m.out_channels) for m in convs] == [
        (2 + 2 * n, 512),
        (512, 256),
        (256, 256),
        (256, 128),
    ]
    linear = [m for m in net.head if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linear] == [256, 256, 256, 2 * n]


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


def test_selector_checkpoint_round_trip_and_half_precision(tmp_path):
    net = SelectorNet(SelectorConfig(n_zones=2, k=5, channels=(8, 8, 8, 8), hidden=(16,)))
    loaded, _ = load_checkpoint(save_checkpoint(tmp_path / "s.pt", net), kind="selector")
    assert loaded.config == net.config
    assert all(
        torch.equal(a, b) for a, b in zip(net.parameters(), loaded.parameters(), strict=True)
    )
    half, _ = load_checkpoint(save_checkpoint(tmp_path / "h.pt", net, half=True))
    history, proposal = torch.randn(4, 5, 6) + 22, torch.randn(4, 2) + 22
    assert all(p.dtype == torch.float32 for p in half.parameters())
    assert torch.allclose(
        half(history, proposal, proposal), net(history, proposal, proposal), atol=1e-2
    )
    with pytest.raises(ValueError, match="holds a selector, expected a predictor"):
        load_checkpoint(tmp_path / "s.pt", kind="predictor")


def test_mismatched_or_foreign_checkpoint_raises(tmp_path):
    path = save_checkpoint(tmp_path / "p.pt", PredictorNet(PredictorConfig(n_zones=1, k=5)))
    with pytest.raises(ValueError, match=r"made for n_zones=1, expected n_zones=4"):
        load_checkpoint(path, n_zones=4)
    with pytest.raises(ValueError, match=r"made for k=5, expected k=20"):
        load_checkpoint(path, k=20)
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="is not a torchrl-hvac checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")


@pytest.mark.parametrize("damage", ["truncate", "foreign"])
def test_a_damaged_checkpoint_says_what_it_is_not_and_gives_no_unsafe_advice(tmp_path, damage):
    path = save_checkpoint(tmp_path / "p.pt", PredictorNet(PredictorConfig(n_zones=1, k=5)))
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    else:
        torch.save({"kind": "predictor", "config": {}, "x": torch.nn.Linear(1, 1)}, path)
    with pytest.raises(ValueError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "is not a torchrl-hvac checkpoint" in message and str(path) in message
    assert "weights_only" not in message and "file an issue" not in message
    assert info.value.__cause__ is None  # torch's advice is not chained in either


@pytest.mark.parametrize("kernel_size, stride", [(3, 2), (3, 1), (5, 2), (1, 1)])
def test_selector_convolution_as_gemm_equals_torch_conv1d(kernel_size, stride):
    from torchrl_hvac.modules.networks import _conv1d_as_gemm

    generator = torch.Generator().manual_seed(0)
    layer = torch.nn.Conv1d(10, 16, kernel_size, stride, padding=kernel_size // 2)
    x = torch.randn(3, 10, 20, generator=generator, requires_grad=True)
    expected = layer(x)
    got = _conv1d_as_gemm(layer, x)
    assert got.shape == expected.shape
    assert torch.allclose(got, expected, atol=1e-5)
    # gradients flow the same way (the selector trains through it)
    (grad_expected,) = torch.autograd.grad(expected.square().sum(), x)
    (grad_got,) = torch.autograd.grad(got.square().sum(), x)
    assert torch.allclose(grad_got, grad_expected, atol=1e-4)


def test_dueling_q_network_centres_its_advantages_and_round_trips(tmp_path):
    net = seeded(
        lambda: QNet(QNetConfig(n_observations=5, n_actions=7, hidden=(8, 6), dueling=True)), 0
    )
    x = torch.randn(3, 5)
    q = net(x)
    h = net.trunk(x)
    # Q - V is the advantage minus its mean over actions: it sums to zero per state
    assert torch.allclose((q - net.value(h)).sum(-1), torch.zeros(3), atol=1e-6)
    loaded, _ = load_checkpoint(
        save_checkpoint(tmp_path / "q.pt", net, {"n_zones": 1}), kind="qnet"
    )
    assert loaded.config.dueling and torch.equal(loaded(x), q)
    with pytest.raises(ValueError, match="dueling QNetConfig needs at least one hidden layer"):
        QNetConfig(hidden=(), dueling=True)


def test_a_zone_factored_q_network_sums_its_zones_values_and_round_trips(tmp_path):
    """Joint action a gives zone i level (a // mⁱ) % m (JointAction's order); its value is the
    sum of the zones' values for their levels, from one MLP shared by the zones."""
    from torchrl_hvac.transforms.actions import JointAction

    columns = ((1, 4), (2, 5), (3, 6))  # three zones, two own columns each; 0 and 7 shared
    config = QNetConfig(n_observations=8, n_actions=4**3, hidden=(8,), zone_columns=columns)
    net = seeded(lambda: QNet(config), 0)
    x = torch.randn(2, 8)
    values = net.zone_values(x)
    assert values.shape == (2, 3, 4)
    levels = JointAction(3, 4).to_levels(torch.arange(64))
    expected = sum(values[:, zone, levels[:, zone]] for zone in range(3))
    assert torch.allclose(net(x), expected, atol=1e-6)
    # one MLP for every zone, told apart by a one-hot: zone 0 reading zone 1's columns is
    # still zone 0
    swapped = net.zone_values(x[:, [0, 2, 1, 3, 5, 4, 6, 7]])
    assert not torch.allclose(swapped[:, 0], values[:, 1])
    loaded, _ = load_checkpoint(
        save_checkpoint(tmp_path / "q.pt", net, {"n_zones": 3}), kind="qnet", n_zones=3
    )
    assert loaded.config.zone_columns == columns and torch.equal(loaded(x), net(x))
    for bad, match in (
        (((1, 4), (2,), (3, 6)), "the same number of columns"),
        (((1, 4), (1, 5), (3, 6)), "distinct and in"),
        (((1, 4), (2, 5), (3, 9)), "distinct and in"),
    ):
        with pytest.raises(ValueError, match=match):
            QNetConfig(n_observations=8, n_actions=64, zone_columns=bad)
    with pytest.raises(ValueError, match="63 actions are no mⁿ"):
        QNetConfig(n_observations=8, n_actions=63, zone_columns=columns)
    with pytest.raises(ValueError, match="no dueling head"):
        QNetConfig(n_observations=8, n_actions=64, zone_columns=columns, dueling=True)
