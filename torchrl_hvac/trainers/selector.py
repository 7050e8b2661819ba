"""Training the proposal selector on self-supervised pairs, and measuring how well it chooses.

Per window and zone, the paper's three pair types, with a fresh draw every epoch:

============================  ==========================  =================================
pair (first, second)          per window                  label
============================  ==========================  =================================
(normal, faulty)              ``normal_pairs`` (3)        first
(faulty, normal)              ``normal_pairs`` (3)        second
(faulty, faulty)              ``faulty_pairs`` (4)        the one closer to the truth
============================  ==========================  =================================

"Normal" is the true temperature at the window's minute, "faulty" a uniform draw in [10, 40] °C
(the IID fault model), and the history carries IID faults at P_sel = 0.3. The label is always
"the proposal closer to the truth", which is the rule all three rows follow.

At run time the second proposal is a *prediction*, close to the truth but never equal to it,
and the first is the true reading whenever the sensor is healthy. No paper pair shows the
selector that case, so given a predictor :func:`train_selector` adds ``predicted_pairs`` run-time
pairs per window: (raw reading under P_sel IID faults, the predictor's output on the faulty
history), labelled the same way. ``predicted_pairs=0`` (or no predictor) trains the paper's
pairs only; docs/predictor.md measures both.

A selector for the closed-loop history (``SelectorConfig(closed_loop=True)``) trains on the
windows the closed loop visits (:func:`~torchrl_hvac.trainers.closed_loop.closed_loop_windows`,
which carry the cleaned history, the minute's reading and the closed loop's prediction) instead
of the paper's pairs: per window, the recorded (reading, prediction) pair and
``predicted_pairs − 1`` more with the reading redrawn as a fault with probability P_sel, the
history as recorded (a cleaned window has no faults to add).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn
from torch.nn import functional as F

from torchrl_hvac import keys
from torchrl_hvac.configs import SelectorTrainingConfig  # noqa: F401  (re-exported)
from torchrl_hvac.modules.networks import SelectorNet, seeded
from torchrl_hvac.trainers.fit import fit
from torchrl_hvac.trainers.predictor import corrupt_histories, held_out_split
from torchrl_hvac.transforms.selector import select


@dataclass
class SelectorPairs:
    """Training pairs: histories ``[P, k, F]``, proposals ``[P, n]`` each, labels ``[P, n]``."""

    history: torch.Tensor
    first: torch.Tensor
    second: torch.Tensor
    label: torch.Tensor

    def __len__(self) -> int:
        return self.history.shape[0]

    def __getitem__(self, index) -> SelectorPairs:
        return SelectorPairs(
            self.history[index], self.first[index], self.second[index], self.label[index]
        )


def closer_label(first: torch.Tensor, second: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """1 where ``second`` is strictly closer to ``truth`` than ``first``, else 0."""
    return ((second - truth).abs() < (first - truth).abs()).long()


def closed_loop_pairs(
    samples: TensorDictBase, config: SelectorTrainingConfig, generator: torch.Generator
) -> SelectorPairs:
    """One epoch's pairs from closed-loop windows ``[L]`` (see the module docstring)."""
    history = samples.get(keys.HISTORY_STATES)
    truth = samples.get(keys.TRUE_TEMPERATURE)
    predicted = samples.get(keys.PROPOSAL_PREDICTED)
    span = config.fault_high_c - config.fault_low_c
    firsts = [samples.get(keys.SENSOR_TEMPERATURE)]
    for _ in range(max(config.predicted_pairs, 1) - 1):
        draw = config.fault_low_c + span * torch.rand(truth.shape, generator=generator)
        faulty = torch.rand(truth.shape, generator=generator) < config.fault_p
        firsts.append(torch.where(faulty, draw, truth))
    replicas = len(firsts)
    first = torch.cat(firsts)
    second = predicted.repeat(replicas, 1)
    return SelectorPairs(
        history.repeat(replicas, 1, 1),
        first,
        second,
        closer_label(first, second, truth.repeat(replicas, 1)),
    )


def make_pairs(
    histories: torch.Tensor,
    truth: torch.Tensor,
    config: SelectorTrainingConfig,
    generator: torch.Generator,
    predictor: nn.Module | None = None,
) -> SelectorPairs:
    """One epoch's self-supervised pairs for windows ``[L, k, F]`` with labels ``[L, n]``.

    Zone ``i`` of replica ``r`` gets pair type ``(r + 3 i) mod R`` of the paper's
    ``R = 2·normal_pairs + faulty_pairs`` slots, so every zone sees every type in the paper's
    proportions while the zones of one sample differ; run-time pairs follow when a predictor
    is given.
    """
    length, n = truth.shape
    paper = 2 * config.normal_pairs + config.faulty_pairs
    extra = config.predicted_pairs if predictor is not None else 0
    replicas = paper + extra
    history = corrupt_histories(histories.repeat(replicas, 1, 1), config.fault_p, generator)
    target = truth.repeat(replicas, 1)
    span = config.fault_high_c - config.fault_low_c
    draws = config.fault_low_c + span * torch.rand(2, *target.shape, generator=generator)
    slot = (torch.arange(replicas)[:, None] + 3 * torch.arange(n)[None, :]) % max(paper, 1)
    slot = slot.repeat_interleave(length, 0)  # [replicas * L, n]
    first = torch.where(slot < config.normal_pairs, target, draws[0])
    second = torch.where(
        (slot >= config.normal_pairs) & (slot < 2 * config.normal_pairs), target, draws[1]
    )
    if extra:
        rows = slice(paper * length, None)
        faulty = torch.rand(extra * length, n, generator=generator) < config.fault_p
        first[rows] = torch.where(faulty, draws[0][rows], target[rows])
        second[rows] = _predict(predictor, history[rows])
    return SelectorPairs(history, first, second, closer_label(first, second, target))


@torch.no_grad()
def _predict(net: nn.Module, histories: torch.Tensor) -> torch.Tensor:
    was_training = net.training
    net.eval()
    out = torch.cat([net(chunk) for chunk in histories.split(4096)])
    net.train(was_training)
    return out


@torch.no_grad()
def _evaluate(net: SelectorNet, pairs: SelectorPairs) -> tuple[float, float]:
    """Held-out (cross-entropy, accuracy) over zone-pairs."""
    net.eval()
    losses, hits = [], []
    for start in range(0, len(pairs), 4096):
        chunk = pairs[start : start + 4096]
        logits = net(chunk.history, chunk.first, chunk.second)
        losses.append(
            F.cross_entropy(logits.reshape(-1, 2), chunk.label.reshape(-1), reduction="sum")
        )
        hits.append((logits.argmax(-1) == chunk.label).sum())
    total = pairs.label.numel()
    return (sum(losses) / total).item(), (sum(hits) / total).item()


@dataclass
class SelectorResult:
    """What :func:`train_selector` returns: the best network and its numbers."""

    net: SelectorNet
    metrics: dict


def train_selector(
    samples: TensorDictBase,
    config: SelectorTrainingConfig | None = None,
    *,
    predictor: nn.Module | None = None,
) -> SelectorResult:
    """Trains a :class:`SelectorNet` with cross-entropy on self-supervised pairs.

    Args:
        samples: windows from :func:`torchrl_hvac.trainers.data.windows` ``[L]``.
        config: how to train. Defaults to :class:`SelectorTrainingConfig` ``()``.

    Keyword Args:
        predictor: a trained predictor for the run-time pairs. Defaults to ``None`` (the
            paper's three pair types only). A closed-loop selector
            (``config.network.closed_loop``) needs none: its ``samples`` come from
            :func:`~torchrl_hvac.trainers.closed_loop.closed_loop_windows` and carry the
            predictions.

    Returns:
        The network with the best held-out loss and its metrics, ``train/loss``, ``val/loss``
        and ``val/accuracy`` per epoch, ``best_epoch``, ``epochs`` and ``diverged_epoch`` (as
        :func:`~torchrl_hvac.trainers.predictor.train_predictor`'s).

    Raises:
        TrainingDiverged: if no epoch gave a finite held-out loss.

    Examples:
        >>> from torchrl_hvac.configs import SelectorTrainingConfig
        >>> from torchrl_hvac.trainers.selector import train_selector
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.modules import OnOffController
        >>> from torchrl_hvac.trainers.data import collect, windows
        >>> env = make_building("single_zone", period=Period("07-01", 1), seed=0,
        ...                     step_minutes=1)
        >>> data = windows(collect(env, OnOffController(1), 300, progress=False), k=5)
        >>> from torchrl_hvac.configs import SelectorConfig
        >>> cfg = SelectorTrainingConfig(network=SelectorConfig(1, 5, (8,) * 4, (16,)),
        ...                              epochs=2, progress=False)
        >>> train_selector(data, cfg).metrics["epochs"]
        2
    """
    config = config if config is not None else SelectorTrainingConfig()
    network = config.network
    histories, labels, split = held_out_split(
        samples, network.k, network.n_zones, config.validation_fraction
    )
    generator = torch.Generator().manual_seed(config.seed)
    net = seeded(lambda: SelectorNet(network), config.seed)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    if network.closed_loop:
        if keys.PROPOSAL_PREDICTED not in samples.keys(True):
            raise ValueError(
                "a closed-loop selector trains on closed_loop_windows(...) samples, which "
                f"carry {keys.PROPOSAL_PREDICTED}; these windows do not"
            )

        def pairs_of(rows: slice, gen: torch.Generator) -> SelectorPairs:
            return closed_loop_pairs(samples[rows], config, gen)

        per_window = max(config.predicted_pairs, 1)
    else:

        def pairs_of(rows: slice, gen: torch.Generator) -> SelectorPairs:
            return make_pairs(histories[rows], labels[rows], config, gen, predictor)

        per_window = (
            2 * config.normal_pairs
            + config.faulty_pairs
            + (config.predicted_pairs if predictor is not None else 0)
        )
    val_pairs = pairs_of(slice(split, None), torch.Generator().manual_seed(config.seed + 1))
    pairs_per_epoch = split * per_window

    def run_epoch(epoch: int, advance) -> dict[str, float]:
        pairs = pairs_of(slice(None, split), generator)
        net.train()
        total = 0.0
        for batch in torch.randperm(len(pairs), generator=generator).split(config.batch_size):
            chunk = pairs[batch]
            logits = net(chunk.history, chunk.first, chunk.second)
            loss = F.cross_entropy(logits.reshape(-1, 2), chunk.label.reshape(-1))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item() * len(batch)
            advance(1)
        val_loss, val_accuracy = _evaluate(net, val_pairs)
        return {
            "train/loss": total / len(pairs),
            "val/loss": val_loss,
            "val/accuracy": val_accuracy,
        }

    fitted = fit(
        net,
        run_epoch,
        name="selector",
        epochs=config.epochs,
        batches_per_epoch=-(-pairs_per_epoch // config.batch_size),
        monitor="val/loss",
        patience=config.patience,
        lr=config.lr,
        log_dir=config.log_dir,
        progress=config.progress,
    )
    metrics = {
        **fitted.history,
        "best_epoch": fitted.best_epoch,
        "epochs": fitted.epochs,
        "diverged_epoch": fitted.diverged_epoch,
        "train_windows": split,
        "val_windows": len(samples) - split,
        "pairs_per_window": len(val_pairs) // (len(samples) - split),
        "predicted_pairs": (predictor is not None or network.closed_loop)
        and config.predicted_pairs > 0,
    }
    return SelectorResult(net=net, metrics=metrics)


@torch.no_grad()
def selection_quality(
    selector: nn.Module, predictor: nn.Module, samples: TensorDictBase, *, margin_k: float = 1.0
) -> dict[str, list[float]]:
    """How well predictor + selector estimate the truth on windows of a faulty trajectory.

    ``samples`` are :func:`~torchrl_hvac.trainers.data.windows` of a trajectory from
    :func:`~torchrl_hvac.trainers.data.with_faults`: each carries the faulty history, the raw
    reading and the fault flag at its minute, and the truth.

    Returns per zone: ``closer_pick`` (share of zone-minutes where the chosen proposal is the
    one closer to the truth; a tie counts as closer), ``let_through`` (share of *faulty*
    zone-minutes where the estimate ends up more than ``margin_k`` off because the faulty
    reading was kept), ``estimate_rmse`` and ``raw_rmse`` in K, ``fault_share`` and
    ``use_predicted`` (how often the prediction was chosen).
    """
    histories = samples.get(keys.HISTORY_STATES)
    reading = samples.get(keys.SENSOR_TEMPERATURE)
    truth = samples.get(keys.TRUE_TEMPERATURE)
    fault = samples.get(keys.SENSOR_FAULT)
    predicted = _predict(predictor, histories)
    choices = [
        select(selector, *chunk)
        for chunk in zip(
            histories.split(4096), reading.split(4096), predicted.split(4096), strict=True
        )
    ]
    use_predicted = torch.cat([c[0] for c in choices])
    estimate = torch.cat([c[1] for c in choices])
    raw_error = (reading - truth).abs().nan_to_num(nan=float("inf"))
    predicted_error = (predicted - truth).abs()
    chosen, other = (
        torch.where(use_predicted, predicted_error, raw_error),
        torch.where(use_predicted, raw_error, predicted_error),
    )
    kept_bad = fault & ~use_predicted & (raw_error > margin_k)
    faulty_minutes = fault.sum(0).clamp(min=1)
    return {
        "closer_pick": (chosen <= other).float().mean(0).tolist(),
        "let_through": (kept_bad.sum(0) / faulty_minutes).tolist(),
        "estimate_rmse": (estimate - truth).pow(2).mean(0).sqrt().tolist(),
        "raw_rmse": _finite_rmse(reading - truth).tolist(),
        "fault_share": fault.float().mean(0).tolist(),
        "use_predicted": use_predicted.float().mean(0).tolist(),
    }


def _finite_rmse(error: torch.Tensor) -> torch.Tensor:
    finite = error.isfinite()
    squared = torch.where(finite, error, 0.0).pow(2).sum(0)
    return (squared / finite.sum(0).clamp(min=1)).sqrt()


def selection_report(
    selector: nn.Module, predictor: nn.Module, trajectory: TensorDictBase, k: int, seed: int = 1
) -> dict[str, dict]:
    """:func:`selection_quality` under the IID (p = 0.3) and the paper's continuous faults
    (p₂ = 0.1, ϖ = 5 minutes), added to a clean trajectory with ``seed``."""
    from torchrl_hvac.trainers.data import windows, with_faults
    from torchrl_hvac.transforms import ContinuousFault, IIDFault

    settings = {"iid_p0.3": [IIDFault(0.3)], "continuous_p0.1_d5": [ContinuousFault(0.1, 5)]}
    return {
        name: selection_quality(
            selector,
            predictor,
            windows(with_faults(trajectory, *models, seed=seed), k=k).reshape(-1),
        )
        for name, models in settings.items()
    }
