"""Model-assisted learning of the temperature predictor from a few labelled days.

A new building has little data. The paper pre-trains the predictor on histories made by a
crude ARX model M of the building (:class:`~torchrl_hvac.trainers.abstract_model.ARXModel`,
fitted on the labelled data) before it meets the labelled data:

1. **Model-assisted self-supervised learning** — k auxiliary tasks on synthetic histories;
   task i masks the indoor temperatures at step i (set to −1 °C) and regresses them. The
   predictor's first three layers are shared by all tasks, each task has a two-layer head of its
   own (:class:`MaskedTemperatureTasks`). ``ssl_rounds`` passes over tasks 1 … k,
   ``ssl_task_epochs`` epochs of ``ssl_samples`` synthetic histories per task.
2. **Model-assisted redirected updating** — ``iterations`` times: Θ = Φ − η₂∇L(Φ) on a fresh
   synthetic batch labelled by M (a plain gradient step), fine-tune Θ on the labelled data for
   l_ft epochs (Adam, η₃) → Θ′, then Φ ← Φ + η₁(Θ′ − Φ) (:func:`redirected_step`; the paper
   prints a minus sign, which moves Φ *away* from the fine-tuned weights — ``sign=-1`` runs it).
3. **Fine-tuning** on the labelled data (:func:`~torchrl_hvac.trainers.predictor.train_predictor`
   started from the pre-trained weights).

The paper's table compares five strategies, all through :meth:`ModelAssistedTrainer.train`:
``labelled_only`` (step 3 from a fresh network), ``distillation`` (supervised training on M's
labels, then step 3), ``ssl`` (1 + 3), ``ru`` (2 + 3) and ``mal`` (1 + 2 + 3). Every strategy
ends with the same step 3 — same epochs, early stopping on the same time-ordered held-out tail —
so the table measures what pre-training adds, not a different labelled budget.

The defaults are the paper's except the learning rates it gives for step 2 and distillation,
η₁ = 1e-4 and η₂ = 1e-6, which move the weights by less than float32 rounding over our
iterations; :meth:`ModelAssistedConfig.paper` keeps them for the ablation. docs/predictor.md
gives the measurements behind the tuned values.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_hvac import keys
from torchrl_hvac._io import progress_bar
from torchrl_hvac.configs import ModelAssistedConfig  # noqa: F401  (re-exported)
from torchrl_hvac.modules.networks import PredictorNet, seeded
from torchrl_hvac.trainers.abstract_model import ARXModel
from torchrl_hvac.trainers.predictor import (
    PredictorTrainingConfig,
    corrupt_histories,
    held_out_split,
    train_epoch,
    train_predictor,
)

#: The settings stage 1 depends on (its weights are shared between runs that agree on them).
SSL_FIELDS = (
    "space",
    "fault_p",
    "shared_layers",
    "mask_value_c",
    "ssl_lr",
    "ssl_batch_size",
    "ssl_rounds",
    "ssl_task_epochs",
    "ssl_samples",
    "seed",
)
#: The paper's table, in its order.
STRATEGIES = ("labelled_only", "distillation", "ssl", "ru", "mal")
#: Which stages each strategy runs before the final fine-tuning.
STAGES = {
    "labelled_only": (),
    "distillation": ("distillation",),
    "ssl": ("ssl",),
    "ru": ("ru",),
    "mal": ("ssl", "ru"),
}


class MaskedTemperatureTasks(nn.Module):
    """Stage 1's network: a predictor's first layers shared by k masked-temperature heads.

    Task i sets every zone's reading at history step i to ``mask_value_c`` and predicts the
    readings that were there, ``[*B, n]`` °C (relative to the predictor's reference, as the
    predictor itself does). The shared layers *are* the predictor's: training the tasks trains
    them in place.

    Args:
        net: the predictor whose first layers are shared.

    Keyword Args:
        shared_layers: how many linear layers are shared. Defaults to ``3``.
        mask_value_c: the masked reading. Defaults to ``-1.0``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.modules import PredictorNet
        >>> from torchrl_hvac.trainers.model_assisted import MaskedTemperatureTasks
        >>> from torchrl_hvac.configs import PredictorConfig
        >>> net = PredictorNet(PredictorConfig(n_zones=2, k=5, hidden=(16, 16, 16)))
        >>> tasks = MaskedTemperatureTasks(net, shared_layers=2)
        >>> tasks(torch.full((3, 5, 6), 22.0), task=4).shape
        torch.Size([3, 2])
    """

    def __init__(self, net: PredictorNet, *, shared_layers: int = 3, mask_value_c: float = -1.0):
        super().__init__()
        c = net.config
        if not 1 <= shared_layers <= len(c.hidden):
            raise ValueError(f"shared_layers must be in [1, {len(c.hidden)}], got {shared_layers}")
        if c.reference == "last":  # the last task would mask its own reference
            raise ValueError(
                "the masked-temperature tasks need a predictor whose reference the mask cannot "
                "hide ('median' or 'fixed'), got reference='last'"
            )
        self.net, self.mask_value_c = net, float(mask_value_c)
        self.trunk = net.mlp[: 2 * shared_layers]  # Linear, ReLU pairs: a view, not a copy
        width = c.hidden[shared_layers - 1]
        head_width = c.hidden[shared_layers] if shared_layers < len(c.hidden) else width
        self.heads = nn.ModuleList(
            nn.Sequential(nn.Linear(width, head_width), nn.ReLU(), nn.Linear(head_width, c.n_zones))
            for _ in range(c.k)
        )

    def mask(self, history: torch.Tensor, task: int) -> torch.Tensor:
        """``history`` with every zone's reading at step ``task`` set to the mask value."""
        masked = history.clone()
        masked[..., task, 1 : 1 + self.net.config.n_zones] = self.mask_value_c
        return masked

    def forward(self, history: torch.Tensor, task: int) -> torch.Tensor:
        if not 0 <= task < len(self.heads):
            raise ValueError(f"task must be in [0, {len(self.heads) - 1}], got {task}")
        net = self.net
        masked = self.mask(history, task)
        reference = net.scaling.zone_reference(masked)
        x = net.scaling(masked, reference, net._squash)
        return self.heads[task](self.trunk(x.flatten(-2))) + reference


@torch.no_grad()
def redirected_step(phi: nn.Module, theta: nn.Module, lr: float, sign: int = 1) -> None:
    """Φ ← Φ + sign · lr · (Θ′ − Φ), in place on ``phi``'s parameters."""
    for p, q in zip(phi.parameters(), theta.parameters(), strict=True):
        p.add_(q - p, alpha=sign * lr)


@dataclass
class ModelAssistedResult:
    """What :meth:`ModelAssistedTrainer.train` returns."""

    net: PredictorNet
    strategy: str
    metrics: dict


class ModelAssistedTrainer:
    """Trains a predictor from labelled windows with an ARX model's help.

    The ARX model is fitted on the labelled windows that train (the held-out tail is kept for
    early stopping). Each stage draws from its own generator seeded by ``config.seed``, so a
    strategy's result does not depend on which strategies ran before it; stage 1's weights are
    computed once and shared by ``ssl`` and ``mal``.

    Args:
        samples: labelled windows ``[L]`` from :func:`~torchrl_hvac.trainers.data.windows`.
        config: how to train. Defaults to :class:`ModelAssistedConfig` ``()``.

    Examples:
        >>> from torchrl_hvac.configs import ModelAssistedConfig
        >>> from torchrl_hvac.trainers.model_assisted import ModelAssistedTrainer
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.modules import OnOffController
        >>> from torchrl_hvac.trainers.data import collect, windows
        >>> env = make_building("single_zone", period=Period("07-01", 1), seed=0,
        ...                     step_minutes=1)
        >>> data = windows(collect(env, OnOffController(1), 400, progress=False), k=5)
        >>> from torchrl_hvac.configs import PredictorConfig
        >>> config = ModelAssistedConfig(
        ...     network=PredictorConfig(1, 5, (32, 32, 32, 32)), ssl_samples=64, ssl_rounds=1,
        ...     ssl_task_epochs=1, iterations=2, final_epochs=2, progress=False)
        >>> result = ModelAssistedTrainer(data, config).train("mal")
        >>> result.metrics["stages"]
        ['ssl', 'ru', 'finetune']
    """

    def __init__(self, samples: TensorDictBase, config: ModelAssistedConfig | None = None):
        self.config = config if config is not None else ModelAssistedConfig()
        c = self.config
        histories, labels, split = held_out_split(
            samples, c.network.k, c.network.n_zones, c.validation_fraction
        )
        self.samples = samples
        self.train_x, self.train_y = histories[:split], labels[:split]
        self.arx = ARXModel(c.network.n_zones, error_window=c.error_window).fit(samples[:split])
        self._ssl_cache: dict[tuple, tuple[dict, dict]] = {}

    def _generator(self, stage: int) -> torch.Generator:
        return torch.Generator().manual_seed(self.config.seed * 1_000 + stage)

    def fresh_net(self) -> PredictorNet:
        """The seeded starting network every strategy shares."""
        return seeded(lambda: PredictorNet(self.config.network), self.config.seed)

    def _synthetic(self, batch: int, generator: torch.Generator) -> TensorDictBase:
        return self.arx.sample_histories(
            batch, self.config.network.k, space=self.config.space, generator=generator
        )

    def _corrupt(self, histories: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        return corrupt_histories(histories, self.config.fault_p, generator)

    def self_supervised(self, net: PredictorNet) -> dict:
        """Stage 1 on ``net`` in place; returns ``{"ssl/loss": [per task pass]}``."""
        c = self.config
        generator = self._generator(1)
        tasks = seeded(
            lambda: MaskedTemperatureTasks(
                net, shared_layers=c.shared_layers, mask_value_c=c.mask_value_c
            ),
            c.seed + 1,
        )
        optimizer = torch.optim.Adam(tasks.parameters(), lr=c.ssl_lr)
        n, k = c.network.n_zones, c.network.k
        losses = []
        passes = [(r, i) for r in range(c.ssl_rounds) for i in range(k)]
        bar = progress_bar(passes, desc="model-assisted SSL", unit="task", progress=c.progress)
        for _, task in bar:
            total, count = 0.0, 0
            for _ in range(c.ssl_task_epochs):
                clean = self._synthetic(c.ssl_samples, generator).get(keys.HISTORY_STATES)
                inputs = self._corrupt(clean, generator)
                targets = clean[:, task, 1 : 1 + n]
                order = torch.randperm(len(clean), generator=generator)
                for batch in order.split(c.ssl_batch_size):
                    loss = (tasks(inputs[batch], task) - targets[batch]).pow(2).mean()
                    optimizer.zero_grad()
                    loss.backward()
                    optimizer.step()
                    total, count = total + loss.item() * len(batch), count + len(batch)
            losses.append(total / max(count, 1))
            bar.set_postfix(task=task, loss=f"{losses[-1]:.4f}")
        return {"ssl/loss": losses}

    def _labelled_task(self, generator: torch.Generator) -> torch.Tensor | slice:
        batches = self.config.finetune_batches
        if batches is None:
            return slice(None)
        count = min(len(self.train_x), batches * self.config.batch_size)
        return torch.randperm(len(self.train_x), generator=generator)[:count]

    def redirected_updating(self, net: PredictorNet) -> dict:
        """Stage 2 on ``net`` (Φ) in place; returns synthetic losses and step sizes."""
        c = self.config
        generator = self._generator(2)
        synthetic_losses, distances = [], []
        bar = progress_bar(
            range(c.iterations), desc="redirected updating", unit="it", progress=c.progress
        )
        for _ in bar:
            batch = self._synthetic(c.synthetic_batch_size, generator)
            theta = copy.deepcopy(net)
            theta.train()
            inputs = self._corrupt(batch.get(keys.HISTORY_STATES), generator)
            loss = (theta(inputs) - batch.get(keys.TRUE_TEMPERATURE)).pow(2).mean()
            if not torch.isfinite(loss):
                raise RuntimeError(
                    f"redirected updating diverged at iteration {len(distances)} (synthetic "
                    f"loss {loss.item()}): lower inner_lr={c.inner_lr} or outer_lr={c.outer_lr}"
                )
            grads = torch.autograd.grad(loss, list(theta.parameters()))
            with torch.no_grad():
                if c.inner_clip_norm is not None:
                    norm = torch.linalg.vector_norm(torch.stack([g.norm() for g in grads]))
                    scale = min(1.0, c.inner_clip_norm / (norm.item() + 1e-12))
                    grads = [g * scale for g in grads]
                for p, g in zip(theta.parameters(), grads, strict=True):
                    p.sub_(g, alpha=c.inner_lr)
            optimizer = torch.optim.Adam(theta.parameters(), lr=c.finetune_lr)
            task = self._labelled_task(generator)
            for _ in range(c.finetune_epochs):
                train_epoch(
                    theta,
                    optimizer,
                    self._corrupt(self.train_x[task], generator),
                    self.train_y[task],
                    c.batch_size,
                    generator,
                )
            with torch.no_grad():
                distance = sum(
                    (q - p).pow(2).sum()
                    for p, q in zip(net.parameters(), theta.parameters(), strict=True)
                ).sqrt()
            redirected_step(net, theta, c.outer_lr, c.sign)
            synthetic_losses.append(loss.item())
            distances.append(distance.item())
            bar.set_postfix(synthetic_loss=f"{loss.item():.4f}", step=f"{distance.item():.3f}")
        return {"ru/synthetic_loss": synthetic_losses, "ru/distance": distances}

    def distill(self, net: PredictorNet) -> dict:
        """Supervised training of ``net`` in place on M's labels (the distillation baseline)."""
        c = self.config
        generator = self._generator(3)
        optimizer = torch.optim.Adam(net.parameters(), lr=c.distill_lr)
        net.train()
        losses = []
        bar = progress_bar(
            range(c.distill_steps), desc="distillation", unit="batch", progress=c.progress
        )
        for _ in bar:
            batch = self._synthetic(c.synthetic_batch_size, generator)
            inputs = self._corrupt(batch.get(keys.HISTORY_STATES), generator)
            loss = (net(inputs) - batch.get(keys.TRUE_TEMPERATURE)).pow(2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        return {"distillation/loss": losses}

    def _pretrained_ssl(self) -> tuple[PredictorNet, dict]:
        c = self.config
        key = tuple(getattr(c, name) for name in SSL_FIELDS)
        if key not in self._ssl_cache:
            net = self.fresh_net()
            metrics = self.self_supervised(net)
            self._ssl_cache[key] = (copy.deepcopy(net.state_dict()), metrics)
        weights, metrics = self._ssl_cache[key]
        net = self.fresh_net()
        net.load_state_dict(weights)
        return net, metrics

    def train(
        self, strategy: str = "mal", *, config: ModelAssistedConfig | None = None
    ) -> ModelAssistedResult:
        """Runs one of :data:`STRATEGIES` and the final fine-tuning.

        Args:
            strategy: ``"labelled_only"``, ``"distillation"``, ``"ssl"``, ``"ru"`` or
                ``"mal"``. Defaults to ``"mal"``.

        Keyword Args:
            config: settings for this run instead of the trainer's (the ARX fit and the
                held-out split stay the trainer's; the network shape must match). Stage 1's
                weights are reused between runs whose stage-1 settings agree. Defaults to
                ``None``.

        Returns:
            The fine-tuned network (float32, eval mode), the strategy and its metrics (each
            stage's losses, ``stages``, and the fine-tuning's held-out numbers).
        """
        if strategy not in STAGES:
            raise ValueError(f"unknown strategy {strategy!r}; expected one of {STRATEGIES}")
        if config is not None:
            fixed = ("network", "error_window", "validation_fraction")
            changed = [n for n in fixed if getattr(config, n) != getattr(self.config, n)]
            if changed:
                raise ValueError(
                    f"config changes {changed}, which the trainer fixed when it was built: "
                    "build a new ModelAssistedTrainer"
                )
        previous = self.config
        self.config = config if config is not None else previous
        try:
            return self._train(strategy)
        finally:
            self.config = previous

    def _train(self, strategy: str) -> ModelAssistedResult:
        c = self.config
        stages = STAGES[strategy]
        if "ssl" in stages:
            net, metrics = self._pretrained_ssl()
            metrics = dict(metrics)
        else:
            net, metrics = self.fresh_net(), {}
        if "distillation" in stages:
            metrics.update(self.distill(net))
        if "ru" in stages:
            metrics.update(self.redirected_updating(net))
        finetune = train_predictor(
            self.samples,
            PredictorTrainingConfig(
                network=c.network,
                fault_p=c.fault_p,
                epochs=c.final_epochs,
                batch_size=c.batch_size,
                lr=c.finetune_lr,
                validation_fraction=c.validation_fraction,
                patience=c.patience,
                seed=c.seed,
                progress=c.progress,
            ),
            init=net,
        )
        metrics.update({f"finetune/{k}": v for k, v in finetune.metrics.items()})
        metrics["stages"] = [*stages, "finetune"]
        return ModelAssistedResult(net=finetune.net, strategy=strategy, metrics=metrics)


def train_model_assisted(
    samples: TensorDictBase, strategy: str = "mal", config: ModelAssistedConfig | None = None
) -> ModelAssistedResult:
    """One strategy from labelled windows: ``ModelAssistedTrainer(samples, config).train()``."""
    return ModelAssistedTrainer(samples, config).train(strategy)
