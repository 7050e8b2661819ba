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
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_hvac import keys
from torchrl_hvac._io import progress_bar
from torchrl_hvac.modules.networks import PredictorConfig, PredictorNet, seeded
from torchrl_hvac.trainers.abstract_model import ARXModel, HistorySpace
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


@dataclass
class ModelAssistedConfig:
    """How :class:`ModelAssistedTrainer` trains; every stage's settings in one place.

    Keyword Args:
        network: the predictor's shape. Defaults to :class:`PredictorConfig` ``()``.
        space: where synthetic histories start (space H). Defaults to :class:`HistorySpace`
            ``()`` (the paper's outdoor range, 10–40 °C).
        error_window: L_e of the ARX correction term, minutes. Defaults to ``10``.
        fault_p: IID fault probability in every history the predictor trains on (synthetic and
            labelled); the paper's data-efficiency table is fault-free (``0``). Defaults to
            ``0.1`` (P_pre, so the result is ready for :class:`TemperaturePredictor`).
        shared_layers: predictor layers shared by the auxiliary tasks. Defaults to ``3``.
        mask_value_c: what a masked temperature reads. Defaults to ``-1.0``.
        ssl_lr: η₀. Defaults to ``1e-3``.
        ssl_batch_size: b_MS. Defaults to ``40``.
        ssl_rounds: l_MS, passes over the k tasks. Defaults to ``2``.
        ssl_task_epochs: l_MSᵢ, epochs per task and pass. Defaults to ``3``.
        ssl_samples: synthetic histories per epoch of stage 1 (the paper does not say).
            Defaults to ``1024``.
        iterations: n_iter of redirected updating (the paper does not say).
            Defaults to ``2000``.
        outer_lr: η₁, the step of Φ toward Θ′ (paper 1e-4). Defaults to ``0.5``.
        inner_lr: η₂, the plain gradient step on a synthetic batch (paper 1e-6).
            Defaults to ``0.3``.
        inner_clip_norm: the synthetic gradient is scaled down to at most this global norm
            before the step (a plain step this large on an untrained network can diverge);
            ``None`` never clips. Defaults to ``1.0``.
        sign: ``+1`` moves Φ toward Θ′ (corrected); ``-1`` is the paper's printed equation.
            Defaults to ``1``.
        synthetic_batch_size: b, synthetic histories per batch of stages 2 and distillation.
            Defaults to ``32``.
        finetune_lr: η₃, Adam's rate on labelled data (steps 2 and 3). Defaults to ``1e-3``.
        finetune_epochs: l_ft, labelled epochs inside each redirected update (paper 3).
            Defaults to ``1``.
        finetune_batches: how much labelled data those epochs cover: ``None`` is all of it
            (the paper's wording; one iteration then costs l_ft full epochs), an integer that
            many fresh random minibatches per iteration (a Reptile-style task, so thousands
            of iterations stay affordable). Defaults to ``1``.
        distill_lr: Adam's rate on M's labels (the paper reads as η₂). Defaults to ``1e-3``.
        distill_steps: synthetic batches of distillation (the paper reads as n_iter).
            Defaults to ``2000``.
        final_epochs: most epochs of the final fine-tuning (the labelled-only baseline
            trains as :func:`train_predictor` does by default). Defaults to ``100``.
        patience: final fine-tuning stops after this many epochs without a better held-out
            RMSE; ``None`` never stops early. Defaults to ``15``.
        batch_size: labelled windows per step. Defaults to ``32``.
        validation_fraction: the labelled time-ordered tail held out. Defaults to ``0.2``.
        seed: seeds every stage. Defaults to ``0``.
        progress: show progress bars. Defaults to ``True``.
    """

    network: PredictorConfig = field(default_factory=PredictorConfig)
    space: HistorySpace = field(default_factory=HistorySpace)
    error_window: int = 10
    fault_p: float = 0.1
    shared_layers: int = 3
    mask_value_c: float = -1.0
    ssl_lr: float = 1e-3
    ssl_batch_size: int = 40
    ssl_rounds: int = 2
    ssl_task_epochs: int = 3
    ssl_samples: int = 1024
    iterations: int = 2000
    outer_lr: float = 0.5
    inner_lr: float = 0.3
    inner_clip_norm: float | None = 1.0
    sign: int = 1
    synthetic_batch_size: int = 32
    finetune_lr: float = 1e-3
    finetune_epochs: int = 1
    finetune_batches: int | None = 1
    distill_lr: float = 1e-3
    distill_steps: int = 2000
    final_epochs: int = 100
    patience: int | None = 15
    batch_size: int = 32
    validation_fraction: float = 0.2
    seed: int = 0
    progress: bool = True

    def __post_init__(self):
        if self.sign not in (1, -1):
            raise ValueError(f"sign must be +1 or -1, got {self.sign}")
        if not 0.0 <= self.fault_p <= 1.0:
            raise ValueError(f"fault_p must be in [0, 1], got {self.fault_p}")
        if not 1 <= self.shared_layers < len(self.network.hidden) + 1:
            raise ValueError(
                f"shared_layers must be in [1, {len(self.network.hidden)}] for hidden widths "
                f"{self.network.hidden}, got {self.shared_layers}"
            )
        counts = (
            "ssl_batch_size",
            "ssl_samples",
            "synthetic_batch_size",
            "batch_size",
            "final_epochs",
        )
        for name in counts:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.finetune_batches is not None and self.finetune_batches < 1:
            raise ValueError(f"finetune_batches must be None or >= 1, got {self.finetune_batches}")
        for name in ("ssl_rounds", "ssl_task_epochs", "iterations", "finetune_epochs"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("ssl_lr", "outer_lr", "inner_lr", "finetune_lr", "distill_lr"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def paper(cls, **overrides) -> ModelAssistedConfig:
        """The paper's settings for stage 2 and distillation, read literally.

        η₁ = 1e-4, η₂ = 1e-6, l_ft = 3 epochs over all labelled data per iteration,
        distillation at η₂ for n_iter batches; n_iter, which the paper does not give, is 20
        (the literal reading costs l_ft full epochs per iteration).
        """
        settings = {
            "outer_lr": 1e-4,
            "inner_lr": 1e-6,
            "distill_lr": 1e-6,
            "iterations": 20,
            "finetune_epochs": 3,
            "finetune_batches": None,
            **overrides,
        }
        settings.setdefault("distill_steps", settings.get("iterations", cls.iterations))
        return cls(**settings)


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
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.modules import OnOffController
        >>> from torchrl_hvac.trainers.data import collect, windows
        >>> env = make_building("single_zone", period=Period("07-01", 1), seed=0,
        ...                     step_minutes=1)
        >>> data = windows(collect(env, OnOffController(1), 400, progress=False), k=5)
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
            The fine-tuned network (float32, eval mode), the strategy and metrics: each
            stage's losses, ``stages``, and the fine-tuning's held-out numbers.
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
