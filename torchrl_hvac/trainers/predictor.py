"""Training the temperature predictor on labelled windows (the paper's "labelled data only").

Histories carry IID sensor faults at P_pre = 0.1 (a fresh draw every epoch, so the network
never sees the same corruption twice); labels are the true temperatures. Adam, MSE on
``T_pre`` (the network adds T_ofs itself). The last ``validation_fraction`` of the windows in
time order is held out, so overlapping windows never straddle the split; early stopping
watches the held-out RMSE under the training faults.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_hvac import keys
from torchrl_hvac.configs import PredictorTrainingConfig  # noqa: F401  (re-exported)
from torchrl_hvac.modules.networks import PredictorNet, seeded
from torchrl_hvac.trainers.fit import fit
from torchrl_hvac.transforms.faults import IIDFault


def corrupt_histories(
    histories: torch.Tensor, p: float, generator: torch.Generator, low=10.0, high=40.0
) -> torch.Tensor:
    """Histories ``[L, k, 2+2n]`` with IID faults on their temperature readings."""
    n = (histories.shape[-1] - 2) // 2
    if p == 0:
        return histories
    readings = histories[..., 1 : 1 + n].reshape(-1, n)
    model = IIDFault(p, low, high)
    model.bind(*readings.shape)
    faulty, _ = model.apply(readings, readings, generator)
    out = histories.clone()
    out[..., 1 : 1 + n] = faulty.reshape(*histories.shape[:-1], n)
    return out


@torch.no_grad()
def predictor_rmse(
    net: nn.Module, samples: TensorDictBase, *, fault_p: float = 0.0, seed: int = 0
) -> torch.Tensor:
    """RMSE per zone ``[n]`` (K) of ``net`` on windows, optionally with IID faults."""
    histories = samples.get(keys.HISTORY_STATES)
    histories = corrupt_histories(histories, fault_p, torch.Generator().manual_seed(seed))
    was_training = net.training
    net.eval()
    predicted = torch.cat([net(chunk) for chunk in histories.split(4096)])
    net.train(was_training)
    return (predicted - samples.get(keys.TRUE_TEMPERATURE)).pow(2).mean(0).sqrt()


def train_epoch(
    net: nn.Module,
    optimizer: torch.optim.Optimizer,
    histories: torch.Tensor,
    labels: torch.Tensor,
    batch_size: int,
    generator: torch.Generator,
    advance=None,
) -> float:
    """One shuffled pass of MSE steps over ``(histories, labels)``; returns the mean loss.

    ``advance(1)`` is called after every batch (a progress bar's ``update``), if given.
    """
    net.train()
    order = torch.randperm(len(histories), generator=generator)
    total = 0.0
    for batch in order.split(batch_size):
        loss = (net(histories[batch]) - labels[batch]).pow(2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        total += loss.item() * len(batch)
        if advance is not None:
            advance(1)
    return total / len(histories)


def held_out_split(
    samples: TensorDictBase, k: int, n_zones: int, validation_fraction: float
) -> tuple[torch.Tensor, torch.Tensor, int]:
    """``(histories, labels, split)`` of windows checked against a network's k and n.

    Rows ``[:split]`` train, rows ``[split:]`` (the time-ordered tail) are held out.
    """
    if samples.batch_dims != 1:
        raise ValueError(f"expected windows of shape [L], got batch shape {tuple(samples.shape)}")
    histories = samples.get(keys.HISTORY_STATES)
    data_k, features = histories.shape[-2:]
    if (data_k, features) != (k, 2 + 2 * n_zones):
        raise ValueError(
            f"the data has k={data_k} and {features} features per row (n={(features - 2) // 2}); "
            f"the network config has k={k}, n={n_zones}"
        )
    split = int(round(len(samples) * (1.0 - validation_fraction)))
    if split < 1 or split >= len(samples):
        raise ValueError(f"{len(samples)} windows are too few to hold out a validation split")
    return histories, samples.get(keys.TRUE_TEMPERATURE), split


@dataclass
class PredictorResult:
    """What :func:`train_predictor` returns: the best network and its numbers."""

    net: PredictorNet
    metrics: dict


def train_predictor(
    samples: TensorDictBase,
    config: PredictorTrainingConfig | None = None,
    *,
    init: PredictorNet | None = None,
) -> PredictorResult:
    """Trains a :class:`PredictorNet` on ``(history, label)`` windows.

    Args:
        samples: windows from :func:`torchrl_hvac.trainers.data.windows` ``[L]``.
        config: how to train. Defaults to :class:`PredictorTrainingConfig` ``()``.

    Keyword Args:
        init: start from a copy of these weights (fine-tuning, as the model-assisted trainer
            does) instead of a fresh seeded network; its config must match
            ``config.network``. Defaults to ``None``.

    Returns:
        The network with the best held-out RMSE and its metrics, ``train/loss`` per epoch,
        ``val/rmse_faulty`` and ``val/rmse_clean`` per zone, ``best_epoch``, ``epochs`` and
        ``diverged_epoch`` (the epoch whose held-out RMSE was not finite, which ended the run
        early; ``None`` if none).

    Raises:
        TrainingDiverged: if no epoch gave a finite held-out RMSE.

    Examples:
        >>> from torchrl_hvac.configs import PredictorTrainingConfig
        >>> from torchrl_hvac.trainers.predictor import train_predictor
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.modules import OnOffController
        >>> from torchrl_hvac.trainers.data import collect, windows
        >>> env = make_building("single_zone", period=Period("07-01", 1), seed=0,
        ...                     step_minutes=1)
        >>> data = windows(collect(env, OnOffController(1), 600, progress=False), k=5)
        >>> from torchrl_hvac.configs import PredictorConfig
        >>> cfg = PredictorTrainingConfig(network=PredictorConfig(1, 5, (32,)), epochs=2,
        ...                               progress=False)
        >>> result = train_predictor(data, cfg)
        >>> result.metrics["epochs"]
        2
    """
    config = config if config is not None else PredictorTrainingConfig()
    network = config.network
    histories, labels, split = held_out_split(
        samples, network.k, network.n_zones, config.validation_fraction
    )
    generator = torch.Generator().manual_seed(config.seed)
    if init is None:
        net = seeded(lambda: PredictorNet(network), config.seed)
    elif init.config != network:
        raise ValueError(
            f"init has config {init.config}, but the training config asks for {network}"
        )
    else:
        net = copy.deepcopy(init)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    train_x, train_y = histories[:split], labels[:split]
    val = samples[split:]

    def run_epoch(epoch: int, advance) -> dict[str, float]:
        corrupted = corrupt_histories(train_x, config.fault_p, generator)
        loss = train_epoch(
            net, optimizer, corrupted, train_y, config.batch_size, generator, advance
        )
        rmse = predictor_rmse(net, val, fault_p=config.fault_p, seed=config.seed).mean().item()
        return {"train/loss": loss, "val/rmse_faulty": rmse}

    fitted = fit(
        net,
        run_epoch,
        name="predictor",
        epochs=config.epochs,
        batches_per_epoch=-(-split // config.batch_size),
        monitor="val/rmse_faulty",
        patience=config.patience,
        lr=config.lr,
        log_dir=config.log_dir,
        progress=config.progress,
    )
    metrics = {
        "train/loss": fitted.history["train/loss"],
        "val/rmse_faulty": predictor_rmse(
            net, val, fault_p=config.fault_p, seed=config.seed
        ).tolist(),
        "val/rmse_clean": predictor_rmse(net, val).tolist(),
        "best_epoch": fitted.best_epoch,
        "epochs": fitted.epochs,
        "diverged_epoch": fitted.diverged_epoch,
        "train_windows": split,
        "val_windows": len(samples) - split,
    }
    return PredictorResult(net=net, metrics=metrics)
