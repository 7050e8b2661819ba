"""Every trainer's and network's settings, in one torch-free module.

These dataclasses are the one home of each default: the trainers and networks take them, and
the command line builds its flags from their fields (``torchrl-hvac COMMAND --help`` shows
these defaults), so the two cannot drift. Nothing here imports torch, which keeps
``torchrl-hvac --help`` and argument errors fast. Each class is also importable from the
module that uses it (``torchrl_hvac.trainers.dqn.DQNConfig``...).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

#: What the DQN observes (:data:`torchrl_hvac.transforms.pipeline.FEATURES`), the paper's
#: state, the paper's plus what drives the bill (price, day of week, current airflow), or that
#: plus the last hour's estimates and airflows (what the building's hidden mass did), or the
#: tariff's plus each zone's mass temperature as an RC model estimates it.
OBSERVATIONS = ("paper", "tariff", "trend", "mass")
#: What the networks predict relative to, the window's median reading, the paper's T_ofs or
#: the window's newest row (for a closed-loop history, whose rows are the loop's estimates).
REFERENCES = ("median", "fixed", "last")
#: Loggers of the DQN trainer.
LOGGERS = ("csv", "tensorboard", "none")
#: The ways frames are collected (one ``Collector`` on a batched env in this process, a
#: ``MultiSyncCollector`` of local worker processes, or TorchRL's ``RayCollector``).
COLLECTORS = ("single", "multi", "ray")


def _check_reference(reference: str) -> None:
    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")


# Network shapes.


@dataclass(frozen=True)
class PredictorConfig:
    """Shape of a :class:`~torchrl_hvac.modules.PredictorNet`; the defaults are the paper's table.

    Keyword Args:
        n_zones: n, zones predicted. Defaults to ``4``.
        k: history length in minutes. Defaults to ``20``.
        hidden: hidden layer widths. Defaults to ``(512, 256, 256, 256, 256)``.
        offset_c: T_ofs, the paper's fixed reference (used when ``reference="fixed"``, and
            to scale absolute temperatures). Defaults to ``22.0``.
        reference: what the network predicts the deviation from: ``"median"`` (the window's
            median reading per zone), ``"fixed"`` (T_ofs, the paper) or ``"last"`` (the
            window's newest row, held within ``last_within_k`` of the window's median, so
            that an untrained correction is persistence; only for a closed-loop history,
            where that row is the loop's own estimate and never a raw faulty reading).
            Defaults to ``"median"``.
        clip_k: relative readings are clipped to ± ``clip_k`` K. Defaults to ``3.0``.
        last_within_k: with ``reference="last"``, the newest row is moved to within this
            many K of the window's median before it is the reference, so that a fault the
            loop let into its window is not persisted. Defaults to ``0.5``.
    """

    n_zones: int = 4
    k: int = 20
    hidden: tuple[int, ...] = (512, 256, 256, 256, 256)
    offset_c: float = 22.0
    reference: str = "median"
    clip_k: float = 3.0
    last_within_k: float = 0.5

    def __post_init__(self):
        if self.n_zones < 1 or self.k < 1 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(
                f"PredictorConfig needs n_zones >= 1, k >= 1 and positive hidden widths, got "
                f"n_zones={self.n_zones}, k={self.k}, hidden={self.hidden}"
            )
        _check_reference(self.reference)
        if not self.clip_k > 0:
            raise ValueError(f"clip_k must be > 0 K, got {self.clip_k}")
        if not self.last_within_k >= 0:
            raise ValueError(f"last_within_k must be >= 0 K, got {self.last_within_k}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @property
    def features(self) -> int:
        """2 + 2n values per history row."""
        return 2 + 2 * self.n_zones


@dataclass(frozen=True)
class SelectorConfig:
    """Shape of a :class:`~torchrl_hvac.modules.SelectorNet`; the widths are the paper's table.

    Keyword Args:
        n_zones: n. Defaults to ``4``.
        k: history length in minutes. Defaults to ``20``.
        channels: Conv1d output channels (the input has 2 + 2n). Defaults to
            ``(512, 256, 256, 128)``.
        hidden: fully connected widths after the 2n proposals are concatenated.
            Defaults to ``(256, 256, 256)``.
        kernel_size: Conv1d kernel, minutes (the paper does not say). Defaults to ``3``.
        stride: Conv1d stride: 2 halves the sequence at every layer, which keeps training
            on 2 CPU cores to minutes (the paper does not say). Defaults to ``2``.
        offset_c: T_ofs, used to scale absolute temperatures. Defaults to ``22.0``.
        reference: ``"median"``, ``"fixed"`` or ``"last"``, as in :class:`PredictorConfig`;
            proposals are measured from the same reference. Defaults to ``"median"``.
        closed_loop: the selector was trained on closed-loop windows (cleaned histories,
            :mod:`torchrl_hvac.transforms.closed_loop`), so
            :func:`~torchrl_hvac.transforms.make_env` runs it there; ``False``: on the raw
            sensor window, once per step (the paper's stack). Defaults to ``False``.
    """

    n_zones: int = 4
    k: int = 20
    channels: tuple[int, ...] = (512, 256, 256, 128)
    hidden: tuple[int, ...] = (256, 256, 256)
    kernel_size: int = 3
    stride: int = 2
    offset_c: float = 22.0
    reference: str = "median"
    closed_loop: bool = False

    def __post_init__(self):
        widths = (*self.channels, *self.hidden)
        if self.n_zones < 1 or self.k < 1 or not self.channels or not self.hidden:
            raise ValueError(
                f"SelectorConfig needs n_zones >= 1, k >= 1, conv channels and hidden widths, "
                f"got n_zones={self.n_zones}, k={self.k}, channels={self.channels}, "
                f"hidden={self.hidden}"
            )
        if min(widths) < 1 or self.kernel_size < 1 or self.stride < 1:
            raise ValueError(
                f"widths, kernel_size and stride must be positive, got channels="
                f"{self.channels}, hidden={self.hidden}, kernel_size={self.kernel_size}, "
                f"stride={self.stride}"
            )
        _check_reference(self.reference)
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @property
    def features(self) -> int:
        """2 + 2n values per history row (the first layer's input channels)."""
        return 2 + 2 * self.n_zones


def _check_control_step(minutes, owner: str) -> int | None:
    """``minutes`` as an int (``None`` kept: the building's own step), or a clear error."""
    if minutes is None:
        return None
    try:
        whole = not isinstance(minutes, bool) and int(minutes) == minutes and minutes >= 1
    except (TypeError, ValueError):
        whole = False
    if not whole:
        raise ValueError(
            f"{owner} control_step_minutes must be a positive whole number of minutes or "
            f"None (the building's own), got {minutes!r}"
        )
    return int(minutes)


def _check_deadband(kelvin, owner: str) -> float | None:
    """``kelvin`` as a float (``None`` kept: the building's own deadband), or a clear error."""
    if kelvin is None:
        return None
    try:
        valid = not isinstance(kelvin, bool) and math.isfinite(kelvin) and kelvin >= 0
    except TypeError:
        valid = False
    if not valid:
        raise ValueError(
            f"{owner} setpoint_deadband_c must be a finite number of kelvin >= 0 or None (the "
            f"building's own), got {kelvin!r}"
        )
    return float(kelvin)


def _check_shared(shared, owner: str) -> None:
    """A clear error unless ``shared`` is a bool."""
    if not isinstance(shared, bool):
        raise ValueError(f"{owner} shared_action must be True or False, got {shared!r}")


@dataclass(frozen=True)
class QNetConfig:
    """Shape of a :class:`~torchrl_hvac.modules.QNet`; the defaults are the paper's four-zone table.

    Keyword Args:
        n_observations: inputs, 9 + n for the paper's state. Defaults to ``13``.
        n_actions: outputs, mⁿ joint airflow settings. Defaults to ``16``.
        hidden: hidden widths. Defaults to ``(50, 100, 200, 400)``.
        features: the observation it was built for, one of :data:`OBSERVATIONS`, so that
            :func:`~torchrl_hvac.evaluation.evaluate` builds the env it needs. Defaults to
            ``"paper"``.
        dueling: a dueling head (Wang et al., 2016): the last hidden layer feeds a state value
            and per-action advantages, Q = V + A − mean(A), so the small differences between
            actions are learnt apart from the large value of the state. Defaults to ``False``
            (the paper's plain MLP).
        zone_columns: the observation columns that belong to each zone (its estimate, its
            airflow, ...), one tuple per zone; when given, the network is *factored over the
            zones* (value decomposition, Sunehag et al., 2018): one MLP shared by the zones
            reads the shared columns, the zone's own and a one-hot of the zone, and gives
            m values, one per airflow level; a joint action's value is the sum of its zones'
            values. The bill and the degree-minutes are sums over zones, so this is the shape
            of the true Q-function where zones do not interact, with n·m outputs to learn
            instead of mⁿ. Defaults to ``()`` (one MLP over the joint actions).
        setpoints_c: the zone setpoints its actions pick (the env's ``setpoints_c``), so that
            :func:`~torchrl_hvac.evaluation.evaluate` builds the env it needs. Defaults to
            ``()``: its actions are airflow levels.
        setpoint_deadband_c: the half deadband of the loop that tracks those setpoints (the
            env's ``setpoint_deadband_c``), K. Defaults to ``None``: the building's own.
        control_step_minutes: the control step it acts on (the building's
            ``control_step_minutes``), so that :func:`~torchrl_hvac.evaluation.evaluate`
            builds the env it needs. Defaults to ``None``: the building's own (15 minutes on
            every preset).
        shared_action: its m actions are one setpoint (or airflow level) every zone takes
            (:func:`~torchrl_hvac.transforms.make_env` ``shared_action``), so that
            :func:`~torchrl_hvac.evaluation.evaluate` builds the env it needs. Defaults to
            ``False``: one action per joint setting, mⁿ.
    """

    n_observations: int = 13
    n_actions: int = 16
    hidden: tuple[int, ...] = (50, 100, 200, 400)
    features: str = "paper"
    dueling: bool = False
    zone_columns: tuple[tuple[int, ...], ...] = ()
    setpoints_c: tuple[float, ...] = ()
    setpoint_deadband_c: float | None = None
    control_step_minutes: int | None = None
    shared_action: bool = False

    def __post_init__(self):
        object.__setattr__(self, "setpoints_c", tuple(float(c) for c in self.setpoints_c))
        _check_shared(self.shared_action, "QNetConfig")
        deadband = _check_deadband(self.setpoint_deadband_c, "QNetConfig")
        object.__setattr__(self, "setpoint_deadband_c", deadband)
        step = _check_control_step(self.control_step_minutes, "QNetConfig")
        object.__setattr__(self, "control_step_minutes", step)
        if self.features not in OBSERVATIONS:
            raise ValueError(
                f"QNetConfig features must be one of {OBSERVATIONS}, got {self.features!r}"
            )
        if self.n_observations < 1 or self.n_actions < 2 or min(self.hidden, default=1) < 1:
            raise ValueError(
                f"QNetConfig needs n_observations >= 1, n_actions >= 2 and positive widths, "
                f"got {self.n_observations}, {self.n_actions}, {self.hidden}"
            )
        if self.dueling and not self.hidden:
            raise ValueError("a dueling QNetConfig needs at least one hidden layer, got hidden=()")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        columns = tuple(tuple(int(c) for c in zone) for zone in self.zone_columns)
        object.__setattr__(self, "zone_columns", columns)
        if columns:
            self._check_factored(columns)

    @property
    def factored_zones(self) -> int:
        """Zones of a factored network (0 for a plain one)."""
        return len(self.zone_columns)

    @property
    def zone_levels(self) -> int:
        """Airflow levels per zone of a factored network (``n_actions ** (1 / n_zones)``)."""
        return round(self.n_actions ** (1.0 / self.factored_zones)) if self.zone_columns else 0

    def _check_factored(self, columns) -> None:
        widths = {len(zone) for zone in columns}
        flat = [c for zone in columns for c in zone]
        problems = []
        if len(widths) != 1 or not flat:
            problems.append(f"every zone needs the same number of columns, got {sorted(widths)}")
        if len(set(flat)) != len(flat) or not all(0 <= c < self.n_observations for c in flat):
            problems.append(f"columns must be distinct and in [0, {self.n_observations})")
        if self.zone_levels**self.factored_zones != self.n_actions:
            n = self.factored_zones
            problems.append(f"{self.n_actions} actions are no mⁿ for n = {n} zones")
        if self.dueling:
            problems.append("a factored network has no dueling head")
        if self.shared_action:
            problems.append("a shared action is one for every zone, with nothing to factor")
        if problems:
            raise ValueError(f"QNetConfig zone_columns={columns}: " + "; ".join(problems))


# Supervised training of the predictor and the selector.


@dataclass(frozen=True)
class TrainingData:
    """The ON-OFF data the predictor and the selector learn from, and the week they are
    measured on.

    Keyword Args:
        start: first training day, MM-DD (before August, the test month). Defaults to
            ``"07-01"``.
        days: training days (the paper's 8). Defaults to ``8``.
        every: days from one training day to the next, ``1`` for consecutive days; more
            spreads them over the season (a policy mix only: one day per trajectory).
            Defaults to ``1``.
        k: history window, minutes. Defaults to ``PredictorConfig.k`` (``20``).
        stride: minutes between windows. Defaults to ``2``.
        eval_start: first day of the measurement week. Defaults to ``"08-01"``.
        eval_days: days measured. Defaults to ``7``.
        policies: what drives the building on the training days: ``"onoff"`` (the paper),
            or a mix such as ``"onoff:4,random:2,dqn:2"``
            (:func:`~torchrl_hvac.trainers.data.collect_mix`). Defaults to ``"onoff"``.
    """

    start: str = "07-01"
    days: int = 8
    every: int = 1
    k: int = PredictorConfig.k
    stride: int = 2
    eval_start: str = "08-01"
    eval_days: int = 7
    policies: str = "onoff"


@dataclass
class PredictorTrainingConfig:
    """How :func:`~torchrl_hvac.trainers.predictor.train_predictor` trains; the defaults are the
    paper's where it gives them.

    Keyword Args:
        network: the predictor's shape (n and k are checked against the data).
            Defaults to :class:`PredictorConfig` ``()``.
        fault_p: P_pre, IID fault probability in the training histories. Defaults to ``0.1``.
        epochs: maximum passes over the training windows. Defaults to ``100``.
        batch_size: windows per step. Defaults to ``32``.
        lr: Adam learning rate. Defaults to ``1e-3``.
        validation_fraction: the time-ordered tail held out. Defaults to ``0.2``.
        patience: epochs without a better held-out RMSE before stopping; ``None`` never stops
            early. Defaults to ``15``.
        seed: seeds initialisation, shuffling and faults. Defaults to ``0``.
        log_dir: folder for a TorchRL CSV log; ``None`` logs nothing. Defaults to ``None``.
        progress: show a progress bar. Defaults to ``True``.
    """

    network: PredictorConfig = field(default_factory=PredictorConfig)
    fault_p: float = 0.1
    epochs: int = 100
    batch_size: int = 32
    lr: float = 1e-3
    validation_fraction: float = 0.2
    patience: int | None = 15
    seed: int = 0
    log_dir: Path | None = None
    progress: bool = True

    def __post_init__(self):
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(
                f"validation_fraction must be in (0, 1), got {self.validation_fraction}"
            )
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise ValueError(
                f"epochs and batch_size must be >= 1 and lr > 0, got {self.epochs}, "
                f"{self.batch_size}, {self.lr}"
            )


@dataclass(frozen=True)
class FreeRunConfig:
    """How :func:`~torchrl_hvac.trainers.free_run.tune_free_run` fine-tunes a predictor on its
    own free runs.

    In the closed loop (:mod:`torchrl_hvac.transforms.closed_loop`) a zone whose readings are
    rejected runs on the predictor's own outputs, for two hours under a held-value attack. A
    predictor trained one minute ahead carries each minute's small error into the next
    window, and the run drifts (docs/predictor.md). Here the predictor is rolled out over
    ``minutes`` minutes of the training days with a random subset of zones reading its own
    outputs (the others their true temperatures, as a healthy sensor gives them) and trained
    on the error over the whole roll-out, back-propagated through it.

    Keyword Args:
        minutes: the roll-out, minutes. Defaults to ``60``.
        steps: Adam steps; ``0`` skips the fine-tuning. Defaults to ``300``.
        batch_size: roll-outs per step. Defaults to ``128``.
        lr: Adam learning rate. Defaults to ``1e-4``.
        free_p: each zone runs free with this probability (one at least). Defaults to ``0.5``.
        check_every: steps between two checks on the held-out days; the best check's weights
            are kept, the untuned ones if no check beats them. Defaults to ``50``.
        horizon_minutes: the free run measured at each check, minutes. Defaults to ``120``.
        seed: seeds the roll-outs' draws. Defaults to ``0``.
        progress: show a progress bar. Defaults to ``True``.
    """

    minutes: int = 60
    steps: int = 300
    batch_size: int = 128
    lr: float = 1e-4
    free_p: float = 0.5
    check_every: int = 50
    horizon_minutes: int = 120
    seed: int = 0
    progress: bool = True

    def __post_init__(self):
        if self.minutes < 1 or self.steps < 0 or self.batch_size < 1 or not self.lr > 0:
            raise ValueError(
                f"FreeRunConfig needs minutes >= 1, steps >= 0, batch_size >= 1 and lr > 0, got "
                f"{self.minutes}, {self.steps}, {self.batch_size}, {self.lr}"
            )
        if not 0.0 <= self.free_p <= 1.0 or self.check_every < 1 or self.horizon_minutes < 1:
            raise ValueError(
                f"FreeRunConfig needs free_p in [0, 1], check_every >= 1 and horizon_minutes "
                f">= 1, got {self.free_p}, {self.check_every}, {self.horizon_minutes}"
            )


@dataclass
class SelectorTrainingConfig:
    """How :func:`~torchrl_hvac.trainers.selector.train_selector` trains; the defaults are the
    paper's where it gives them.

    Keyword Args:
        network: the selector's shape. Defaults to :class:`SelectorConfig` ``()``.
        fault_p: P_sel, IID fault probability in the histories (and of a faulty raw reading
            in the run-time pairs). Defaults to ``0.3``.
        normal_pairs: faulty draws per normal value, for each of the two orders.
            Defaults to ``3``.
        faulty_pairs: (faulty, faulty) draws per history. Defaults to ``4``.
        predicted_pairs: run-time (raw, predicted) pairs per history, used when a predictor
            is given. Defaults to ``4``.
        fault_low_c: lowest faulty value, °C. Defaults to ``10.0``.
        fault_high_c: highest faulty value, °C. Defaults to ``40.0``.
        epochs: maximum passes. Defaults to ``50``.
        batch_size: pairs per step (the paper does not say). Defaults to ``128``.
        lr: Adam learning rate. Defaults to ``1e-4``.
        validation_fraction: the time-ordered tail held out. Defaults to ``0.2``.
        patience: epochs without a better held-out loss before stopping; ``None`` never stops
            early. Defaults to ``None``.
        seed: seeds initialisation, shuffling, pairs and faults. Defaults to ``0``.
        log_dir: folder for a TorchRL CSV log; ``None`` logs nothing. Defaults to ``None``.
        progress: show a progress bar. Defaults to ``True``.
    """

    network: SelectorConfig = field(default_factory=SelectorConfig)
    fault_p: float = 0.3
    normal_pairs: int = 3
    faulty_pairs: int = 4
    predicted_pairs: int = 4
    fault_low_c: float = 10.0
    fault_high_c: float = 40.0
    epochs: int = 50
    batch_size: int = 128
    lr: float = 1e-4
    validation_fraction: float = 0.2
    patience: int | None = None
    seed: int = 0
    log_dir: Path | None = None
    progress: bool = True

    def __post_init__(self):
        if not 0.0 <= self.fault_p <= 1.0:
            raise ValueError(f"fault probability must be in [0, 1], got {self.fault_p}")
        counts = (self.normal_pairs, self.faulty_pairs, self.predicted_pairs)
        if min(counts) < 0 or 2 * self.normal_pairs + self.faulty_pairs < 1:
            raise ValueError(
                f"pair counts must be >= 0 with at least one paper pair, got normal_pairs="
                f"{self.normal_pairs}, faulty_pairs={self.faulty_pairs}, predicted_pairs="
                f"{self.predicted_pairs}"
            )
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise ValueError(
                f"epochs and batch_size must be >= 1 and lr > 0, got {self.epochs}, "
                f"{self.batch_size}, {self.lr}"
            )
        if not self.fault_low_c <= self.fault_high_c:
            raise ValueError(
                f"fault value range needs low <= high, got {self.fault_low_c}, {self.fault_high_c}"
            )


# The DQN controller.


#: The first day of the DQN's demonstrations (:class:`DQNConfig` ``demo_days``), and how many
#: days they may run: the training months, June to September.
DEMO_START = "06-01"
DEMO_DAYS_MAX = 122


@dataclass
class DQNConfig:
    """Everything :func:`~torchrl_hvac.trainers.dqn.make_dqn_trainer` builds; the defaults are
    the paper's where it gives them.

    The reward weights are the building's (``BuildingConfig``: α = 1e-3 on cost, β = 6.25e-4
    on degree-minutes outside the band, the paper's), overridable here.

    Keyword Args:
        preset: building preset. Defaults to ``"four_zone"``.
        backend: simulator. Defaults to ``"rc"``.
        num_envs: buildings simulated together, each on its own random day (collection cost
            hardly grows with it). Defaults to ``64``.
        total_frames: control steps to train for, over all buildings. Defaults to ``200_000``.
        frames_per_batch: control steps per collection. Defaults to ``384``.
        optim_steps_per_batch: gradient steps per collection (one per 8 frames: the
            trainer's gradient step, not the env, bounds the speed). Defaults to ``48``.
        init_random_frames: uniformly random steps before learning. Defaults to ``2_000``.
        buffer_size: replay capacity, transitions. Defaults to ``100_000``.
        batch_size: transitions per gradient step (the paper: 32; see docs/controllers.md).
            Defaults to ``128``.
        gamma: discount per control step. Defaults to ``0.99``.
        lr: Adam learning rate. Defaults to ``2.5e-4``.
        hidden: Q-network hidden widths. Defaults to ``(50, 100, 200, 400)``.
        eps_init: initial exploration rate. Defaults to ``1.0``.
        eps_end: final exploration rate. Defaults to ``0.05``.
        eps_frames: frames over which epsilon anneals. Defaults to ``100_000``.
        target_update: ``"hard"`` (``HardUpdate``) or ``"soft"`` (Polyak, ``SoftUpdate``).
            Defaults to ``"hard"``.
        target_tau: soft-update rate per gradient step. Defaults to ``0.005``.
        target_update_interval: gradient steps between hard target updates. Defaults to
            ``2000``.
        double_dqn: double DQN targets (``DQNLoss(double_dqn=True)``). Defaults to ``True``.
        n_steps: rewards summed into one target (TorchRL's ``MultiStep`` on each collected
            batch, bootstrapping ``gamma ** n`` ahead; a batch's last steps look ahead less, so
            keep ``frames_per_batch / num_envs`` a few times ``n_steps``); ``1`` is the paper's
            one-step target. Defaults to ``1``.
        dueling: a dueling Q-network head (:class:`QNetConfig` ``dueling``). Defaults to
            ``False``.
        factored: a Q-network factored over the zones, one MLP shared by the zones whose
            values add up to the joint action's (:class:`QNetConfig` ``zone_columns``): n·m
            outputs instead of mⁿ. Defaults to ``False``.
        shared_action: one action for every zone (:func:`~torchrl_hvac.transforms.make_env`
            ``shared_action``): m outputs, the setpoint (or airflow level) every zone takes,
            a building-wide schedule. Defaults to ``False``: mⁿ joint settings.
        reward_offset: added to every training reward (TorchRL's ``RewardScaling`` on the
            training env; evaluations score the building's own reward). A constant does not
            change which policy is best, since no episode terminates (they are truncated), but a
            step's mean reward (about −2.4e-4 on one zone at α = 3e-3; the training log's
            ``r_training``) makes every Q-value about −2.4e-2 while actions differ by 1e-5;
            offsetting by minus that mean ("reward centering", Naik et al., 2024) leaves the
            network the differences to learn. Defaults to ``0.0``.
        prioritized: prioritized replay (``TensorDictPrioritizedReplayBuffer``, α = 0.6,
            β = 0.4; the stock trainer updates the priorities from the TD errors) instead of
            uniform. Defaults to ``False``.
        demo_days: days of demonstrations put in the replay buffer before training: the
            receding-horizon MPC (:class:`MPCConfig` ``()``: perfect forecast, acting once per
            control step on the RC model of the preset) run from June 1 on ``demo_envs``
            buildings of the training env, its transitions collected by a stock ``Collector``
            (with the same ``MultiStep``) and added as the trainer adds its own; collected
            frames then replace them in turn (first in, first out). ``0``: none. Defaults to
            ``0``.
        demo_envs: buildings the demonstrations run on at once. Defaults to ``8``.
        demo_epsilon: the fraction of the demonstrations' steps whose action is drawn
            uniformly at random instead of the MPC's (TorchRL's ``EGreedyModule`` after the
            MPC), so the buffer also holds the actions the MPC would not take. Defaults to
            ``0.0``.
        value_shaping: add a potential-based shaping term to the training reward
            (:class:`~torchrl_hvac.transforms.ValueShaping`): the perfect-foresight bound's
            shadow prices of each zone's air and walls over July, by time of week, on the RC
            preset of the same name (:func:`~torchrl_hvac.control.state_values`).
            It leaves the optimal policy unchanged and pays for cold when it is stored; the
            validation week and every evaluation score the unshaped reward. Needs
            ``features="mass"`` (the potential is a function of the walls' temperature) and a
            preset. Defaults to ``False``.
        shaping_scale: multiplies the shaping's potential; ``1`` takes the bound's
            cost-to-go as it is, and any positive scale leaves the optimum unchanged.
            Defaults to ``1.0``.
        cost_weight: α, or ``None`` for the building's. Defaults to ``None``.
        violation_weight: β, or ``None`` for the building's. Defaults to ``None``.
        eval_interval: frames between greedy evaluations; ``0`` never. Defaults to ``10_000``.
        eval_start: first day of the validation period the greedy policy is scored on (a
            July week: August is the test month). Defaults to ``"07-18"``.
        eval_days: days of the validation period. Defaults to ``7``.
        keep_best: keep the Q-network with the best validation return rather than the last
            one (DQN's greedy policy swings between evaluations). Defaults to ``True``.
        seed: seeds the env, the networks and exploration. Defaults to ``0``.
        features: the observation, one of :data:`OBSERVATIONS`. Defaults to ``"paper"``.
        airflow_levels: airflow levels per zone (the action has ``airflow_levels ** n``
            joint settings). Defaults to ``2`` (the paper's on/off).
        setpoints: the zone setpoints the action picks from, °C (the building's
            ``setpoints_c``): every control step the DQN picks one per zone and a per-minute
            deadband loop in the building tracks it with on/off airflow (the action has
            ``len(setpoints) ** n`` joint settings; ``airflow_levels`` must stay ``2``).
            Defaults to ``()``: the DQN picks the airflow itself, held over the step.
        setpoint_deadband_c: half the width of that loop's deadband, K (the building's
            ``setpoint_deadband_c``: full airflow above setpoint + it, off below setpoint − it).
            Only with ``setpoints``. Defaults to ``None``: the building's own, 0.4 K.
        control_step_minutes: the building's control step, the minutes between the DQN's
            decisions (the building's ``control_step_minutes``; its forecasts are spaced by
            it too). A frame is one control step, so ``total_frames``, ``eps_frames`` and
            ``eval_interval`` count these steps and a step's reward sums its minutes: scale
            ``reward_offset`` with the step. Defaults to ``None``: the building's own, 15.
        init_qnet: start from the Q-network in this checkpoint (e.g. one trained on the RC
            building, to fine-tune on EnergyPlus) instead of a fresh one; ``hidden`` is then
            the checkpoint's. Defaults to ``None``.
        collector: ``"single"`` (one ``Collector`` stepping all ``num_envs`` buildings in this
            process), ``"multi"`` (``MultiSyncCollector``: ``num_collectors`` local processes)
            or ``"ray"`` (``RayCollector``: ``num_collectors`` Ray actors, local or on the
            cluster at ``ray_address``); each worker simulates ``num_envs / num_collectors``
            buildings, seeded ``seed + i``. Defaults to ``"single"``.
        num_collectors: workers of the ``"multi"`` and ``"ray"`` collectors (``"single"``
            ignores it). Defaults to ``2``.
        ray_address: the Ray cluster of ``collector="ray"``; ``None`` starts a local Ray
            instance (loopback, one CPU per collector). Defaults to ``None``.
        log_dir: folder for logs and checkpoints. Defaults to ``Path("runs/dqn")``.
        logger: ``"csv"``, ``"tensorboard"`` or ``"none"``. Defaults to ``"csv"``.
        progress: show a progress bar. Defaults to ``True``.
    """

    preset: str = "four_zone"
    backend: str = "rc"
    num_envs: int = 64
    total_frames: int = 200_000
    frames_per_batch: int = 384
    optim_steps_per_batch: int = 48
    init_random_frames: int = 2_000
    buffer_size: int = 100_000
    batch_size: int = 128
    gamma: float = 0.99
    lr: float = 2.5e-4
    hidden: tuple[int, ...] = (50, 100, 200, 400)
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_frames: int = 100_000
    target_update: str = "hard"
    target_tau: float = 0.005
    target_update_interval: int = 2000
    double_dqn: bool = True
    n_steps: int = 1
    dueling: bool = False
    factored: bool = False
    shared_action: bool = False
    reward_offset: float = 0.0
    prioritized: bool = False
    demo_days: int = 0
    demo_envs: int = 8
    demo_epsilon: float = 0.0
    value_shaping: bool = False
    shaping_scale: float = 1.0
    cost_weight: float | None = None
    violation_weight: float | None = None
    eval_interval: int = 10_000
    eval_start: str = "07-18"
    eval_days: int = 7
    keep_best: bool = True
    seed: int = 0
    features: str = "paper"
    airflow_levels: int = 2
    setpoints: tuple[float, ...] = ()
    setpoint_deadband_c: float | None = None
    control_step_minutes: int | None = None
    init_qnet: Path | None = None
    collector: str = "single"
    num_collectors: int = 2
    ray_address: str | None = None
    log_dir: Path = field(default_factory=lambda: Path("runs/dqn"))
    logger: str = "csv"
    progress: bool = True

    def __post_init__(self):
        positive = {
            "num_envs": self.num_envs,
            "total_frames": self.total_frames,
            "frames_per_batch": self.frames_per_batch,
            "optim_steps_per_batch": self.optim_steps_per_batch,
            "buffer_size": self.buffer_size,
            "batch_size": self.batch_size,
            "eps_frames": self.eps_frames,
            "target_update_interval": self.target_update_interval,
            "eval_days": self.eval_days,
            "n_steps": self.n_steps,
            "num_collectors": self.num_collectors,
            "demo_envs": self.demo_envs,
        }
        bad = {name: value for name, value in positive.items() if int(value) < 1}
        if bad:
            raise ValueError(f"these DQN settings must be >= 1: {bad}")
        if self.frames_per_batch % self.num_envs:
            raise ValueError(
                f"frames_per_batch ({self.frames_per_batch}) must be a multiple of num_envs "
                f"({self.num_envs})"
            )
        if not 0 <= int(self.demo_days) <= DEMO_DAYS_MAX:
            raise ValueError(
                f"demo_days must be in [0, {DEMO_DAYS_MAX}] (June to September), got "
                f"{self.demo_days}"
            )
        if self.value_shaping:
            from torchrl_hvac.envs.spec import PRESETS, building_name

            if self.features != "mass" or self.preset not in PRESETS:
                raise ValueError(
                    "value_shaping needs features='mass' (its potential reads the walls' "
                    f"temperature) and an RC preset for the bound {list(PRESETS)}, got "
                    f"features={self.features!r} and preset {building_name(self.preset)!r}"
                )
        if not self.shaping_scale > 0.0:
            raise ValueError(f"shaping_scale must be > 0, got {self.shaping_scale}")
        if not 0.0 <= self.demo_epsilon <= 1.0:
            raise ValueError(f"demo_epsilon must be in [0, 1], got {self.demo_epsilon}")
        if not 0.0 < self.gamma <= 1.0 or not self.lr > 0:
            raise ValueError(f"gamma must be in (0, 1] and lr > 0, got {self.gamma}, {self.lr}")
        if not 0.0 <= self.eps_end <= self.eps_init <= 1.0:
            raise ValueError(
                f"need 0 <= eps_end <= eps_init <= 1, got {self.eps_end}, {self.eps_init}"
            )
        if self.target_update not in ("soft", "hard") or not 0.0 < self.target_tau <= 1.0:
            raise ValueError(
                f"target_update must be 'soft' or 'hard' and target_tau in (0, 1], got "
                f"{self.target_update!r}, {self.target_tau}"
            )
        if self.collector not in COLLECTORS:
            raise ValueError(f"collector must be one of {COLLECTORS}, got {self.collector!r}")
        if self.collector != "single" and (
            self.num_envs % self.num_collectors or self.frames_per_batch % self.num_collectors
        ):
            raise ValueError(
                f"num_envs ({self.num_envs}) and frames_per_batch ({self.frames_per_batch}) must "
                f"be multiples of num_collectors ({self.num_collectors})"
            )
        if self.logger not in LOGGERS:
            raise ValueError(f"logger must be one of {LOGGERS}, got {self.logger!r}")
        if self.features not in OBSERVATIONS:
            raise ValueError(f"features must be one of {OBSERVATIONS}, got {self.features!r}")
        if int(self.airflow_levels) < 2:
            raise ValueError(f"airflow_levels must be >= 2, got {self.airflow_levels}")
        self.setpoints = tuple(float(c) for c in self.setpoints)
        if self.setpoints and int(self.airflow_levels) != 2:
            raise ValueError(
                f"setpoints={self.setpoints} run each zone's on/off loop: leave airflow_levels "
                f"at 2, got {self.airflow_levels}"
            )
        if self.setpoints and self.demo_days:
            raise ValueError(
                "the demonstrations' MPC acts on airflow levels, not setpoints: use "
                "demo_days=0 with setpoints"
            )
        _check_shared(self.shared_action, "DQNConfig")
        if self.shared_action and (self.factored or self.demo_days):
            raise ValueError(
                "shared_action gives every zone one action: it has no zones to factor "
                f"(factored={self.factored}) and the MPC's demonstrations act per zone "
                f"(demo_days={self.demo_days}); leave both off"
            )
        self.setpoint_deadband_c = _check_deadband(self.setpoint_deadband_c, "DQNConfig")
        if self.setpoint_deadband_c is not None and not self.setpoints:
            raise ValueError(
                f"setpoint_deadband_c={self.setpoint_deadband_c} sets the setpoint loop's "
                "deadband: give setpoints too, or leave it None"
            )
        self.control_step_minutes = _check_control_step(self.control_step_minutes, "DQNConfig")
        self.hidden = tuple(int(h) for h in self.hidden)
        self.log_dir = Path(self.log_dir)

    def reward_overrides(self) -> dict:
        """The reward weights to pass to the building, where set."""
        weights = {"cost_weight": self.cost_weight, "violation_weight": self.violation_weight}
        return {name: value for name, value in weights.items() if value is not None}

    def env_options(self) -> dict:
        """What :func:`~torchrl_hvac.transforms.make_env` needs beyond the preset: the
        observation, the airflow levels (or setpoints and their loop's deadband), the control
        step and the reward weights."""
        setpoints = {"setpoints_c": self.setpoints} if self.setpoints else {}
        if self.setpoint_deadband_c is not None:
            setpoints["setpoint_deadband_c"] = self.setpoint_deadband_c
        step = self.control_step_minutes
        return {
            "features": self.features,
            "airflow_levels": int(self.airflow_levels),
            **setpoints,
            **({"shared_action": True} if self.shared_action else {}),
            **({"control_step_minutes": step} if step is not None else {}),
            **self.reward_overrides(),
        }


#: The DQN settings measured best in docs/controllers.md ("A DQN that beats them"), over the
#: paper's :class:`DQNConfig` defaults, per preset: five airflow levels, the ``"tariff"``
#: observation, α = 3e-3 and reward centering (``reward_offset``, minus the mean training
#: reward of a step), four zones factored over the zones. Seed 2 is the single-zone RC run with
#: the best July return, used on EnergyPlus without a seed search there. ``reproduce`` trains
#: these from scratch (on RC with :data:`RC_DQN` on top); ``train-dqn`` takes them as flags.
TUNED_DQN = {
    "single_zone": {
        "airflow_levels": 5,
        "features": "tariff",
        "cost_weight": 3e-3,
        "reward_offset": 2.4e-4,
        "seed": 2,
    },
    "four_zone": {
        "airflow_levels": 5,
        "features": "tariff",
        "factored": True,
        "cost_weight": 3e-3,
        "reward_offset": 4.5e-4,
        "seed": 2,
    },
}

#: What the shipped RC weights (``make pretrained-dqn``) add to :data:`TUNED_DQN`: 400,128
#: frames on the 64 buildings, epsilon annealed over the first 100,000 of them (``train-dqn``
#: otherwise anneals over half the frames); the walls' temperature in the observation
#: (``"mass"``) with the bound's shadow prices as a reward potential (``value_shaping``),
#: which only RC has an LP for; and the seed whose policy had the best July return among the
#: seeds trained so (one zone 0, 1, 2: seed 2; four zones 0, 1, 2: seed 2). August never picks
#: (docs/controllers.md, "The bound's shadow prices as a reward potential").
RC_DQN = {
    preset: {
        "total_frames": 400_128,
        "eps_frames": 100_000,
        "features": "mass",
        "value_shaping": True,
        "seed": 2,
    }
    for preset in ("single_zone", "four_zone")
}


def exploration_frames(total_frames: int, eps_frames: int = 0) -> int:
    """The frames epsilon anneals over: ``eps_frames`` where set (a recipe's, or
    ``train-dqn --eps-frames``), else half of ``total_frames``, as ``train-dqn`` does.

    Examples:
        >>> from torchrl_hvac.configs import exploration_frames
        >>> exploration_frames(400_128), exploration_frames(400_128, 100_000)
        (200064, 100000)
    """
    return eps_frames or max(1, total_frames // 2)


def dqn_recipe(preset: str, backend: str = "rc") -> dict:
    """The tuned DQN recipe for ``preset`` on ``backend``, as :class:`DQNConfig` fields:
    :data:`TUNED_DQN`, with :data:`RC_DQN`'s frames and seed on RC (the shipped weights').
    What ``train-dqn --recipe tuned`` and ``reproduce`` train.

    Examples:
        >>> from torchrl_hvac.configs import dqn_recipe
        >>> dqn_recipe("four_zone")["total_frames"], dqn_recipe("four_zone", "energyplus")["seed"]
        (400128, 2)
    """
    if preset not in TUNED_DQN:
        raise ValueError(
            f"the tuned DQN recipe is for the presets {list(TUNED_DQN)}, got preset {preset!r}"
            " (train your own building with train-dqn's flags)"
        )
    return {**TUNED_DQN[preset], **(RC_DQN[preset] if backend == "rc" else {})}


# Model-assisted learning.


@dataclass(frozen=True)
class HistorySpace:
    """The physical ranges synthetic histories start from (the paper's space H).

    Keyword Args:
        zone_temperature_c: ``(low, high)`` of a first zone temperature, °C.
            Defaults to ``(16.0, 32.0)``.
        outdoor_temperature_c: ``(low, high)`` of the outdoor temperature, °C; it then random
            walks inside this range. Defaults to ``(10.0, 40.0)``.
        outdoor_step_k: standard deviation of the outdoor temperature's change per minute, K.
            Defaults to ``0.02``.
        airflow_levels: how many evenly spaced airflow fractions from 0 to 1 a zone can take
            (the env's ``airflow_levels``). Defaults to ``2``.
        switch_p: probability per minute that a zone draws a new airflow level; the rest of
            the time it holds the last one, as a thermostat or a held control step does.
            Defaults to ``0.1``.
    """

    zone_temperature_c: tuple[float, float] = (16.0, 32.0)
    outdoor_temperature_c: tuple[float, float] = (10.0, 40.0)
    outdoor_step_k: float = 0.02
    airflow_levels: int = 2
    switch_p: float = 0.1

    def __post_init__(self):
        for name in ("zone_temperature_c", "outdoor_temperature_c"):
            low, high = getattr(self, name)
            if not low < high:
                raise ValueError(f"{name} must be (low, high) with low < high, got {(low, high)}")
        if self.airflow_levels < 2:
            raise ValueError(f"airflow_levels must be >= 2, got {self.airflow_levels}")
        if not 0.0 <= self.switch_p <= 1.0:
            raise ValueError(f"switch_p must be in [0, 1], got {self.switch_p}")
        if self.outdoor_step_k < 0:
            raise ValueError(f"outdoor_step_k must be >= 0 K, got {self.outdoor_step_k}")


@dataclass
class ModelAssistedConfig:
    """How :class:`~torchrl_hvac.trainers.model_assisted.ModelAssistedTrainer` trains; every
    stage's settings in one place.

    Keyword Args:
        network: the predictor's shape. Defaults to :class:`PredictorConfig` ``()``.
        space: where synthetic histories start (space H). Defaults to :class:`HistorySpace`
            ``()`` (the paper's outdoor range, 10–40 °C).
        error_window: L_e of the ARX correction term, minutes. Defaults to ``10``.
        fault_p: IID fault probability in every history the predictor trains on (synthetic and
            labelled); the paper's data-efficiency table is fault-free (``0``). Defaults to
            ``0.1`` (P_pre, so the result is ready for
            :class:`~torchrl_hvac.transforms.TemperaturePredictor`).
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
            trains as :func:`~torchrl_hvac.trainers.predictor.train_predictor` does by
            default). Defaults to ``100``.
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


# Evaluation.

#: What the model-predictive controller assumes about the weather ahead.
FORECASTS = ("perfect", "persistence")


@dataclass(frozen=True)
class RuleConfig:
    """The rule-based controllers a building engineer would write, run every minute on the
    raw sensor (``evaluate``'s ``thermostat`` and ``precool``).

    The band-edge thermostat cools at full airflow above ``on_above_c`` and stops below
    ``off_below_c``: it rides just under the top of the 19–24 °C band, where holding the zone
    costs least. The pre-cooling schedule uses the same band, except on weekday mornings
    (``precool_hours``, before the tariff's 12:00 peak) when it cools the zone and its mass
    down to the ``precool_*`` band while electricity is cheaper, then coasts into the peak.

    Keyword Args:
        on_above_c: thermostat on above this, °C. Defaults to ``23.8``.
        off_below_c: thermostat off below this, °C. Defaults to ``23.0``.
        precool_hours: ``(start, end)`` hours of the weekday pre-cooling window.
            Defaults to ``(6.0, 12.0)``.
        precool_on_above_c: on above this during pre-cooling, °C. Defaults to ``20.4``.
        precool_off_below_c: off below this during pre-cooling, °C. Defaults to ``19.6``.
        precool_weekends: pre-cool on weekends too (the default tariff has no weekend peak).
            Defaults to ``False``.
    """

    on_above_c: float = 23.8
    off_below_c: float = 23.0
    precool_hours: tuple[float, float] = (6.0, 12.0)
    precool_on_above_c: float = 20.4
    precool_off_below_c: float = 19.6
    precool_weekends: bool = False

    def __post_init__(self):
        for low, high in (
            ("off_below_c", "on_above_c"),
            ("precool_off_below_c", "precool_on_above_c"),
        ):
            if not getattr(self, low) < getattr(self, high):
                raise ValueError(
                    f"RuleConfig needs {low} < {high}, got {getattr(self, low)} and "
                    f"{getattr(self, high)}"
                )
        start, end = self.precool_hours
        if not 0 <= start <= end <= 24:
            raise ValueError(
                f"RuleConfig precool_hours must satisfy 0 <= start <= end <= 24, got {start, end}"
            )


#: The rules' thresholds per backend. On RC the defaults; on EnergyPlus the band retuned on
#: its July validation week (``benchmarks/energyplus_rules.py``): its zone air follows the
#: fan within minutes, so a fan stopped at 23.0 °C lets the air pass 24 °C before the next
#: minute's reading, and the highest band that held July at θ ≤ 0.1 % is 22.4–23.2 °C.
BACKEND_RULES = {"rc": RuleConfig(), "energyplus": RuleConfig(on_above_c=23.2, off_below_c=22.4)}


def rule_recipe(backend: str = "rc") -> RuleConfig:
    """The rules' thresholds for ``backend`` (:data:`BACKEND_RULES`; the defaults on any
    other, an FMU's included): what ``evaluate`` and the fault reports run ``thermostat``
    and ``precool`` with unless given a :class:`RuleConfig`.

    Examples:
        >>> from torchrl_hvac.configs import rule_recipe
        >>> rule_recipe("energyplus").on_above_c, rule_recipe("rc").on_above_c
        (23.2, 23.8)
    """
    return BACKEND_RULES.get(backend, RuleConfig())


@dataclass(frozen=True)
class MPCConfig:
    """The receding-horizon controller on the RC model
    (:class:`~torchrl_hvac.control.MPCController`).

    Every control step it solves the cooling program over the next ``horizon_hours`` from the
    state its observer estimates out of the temperature it reads, and plays the airflow level
    whose predicted end-of-step temperature is closest to the plan's; with ``act_minutes``
    it acts that often inside the step (1: every minute), each time the level whose predicted
    temperature at the end of those minutes is closest to the step's plan, as a supervisory
    controller with a fast local loop does.

    Keyword Args:
        horizon_hours: how far ahead it plans. Defaults to ``12.0`` (from 06:00 it sees the
            whole afternoon peak).
        forecast: ``"perfect"`` (the weather that will happen) or ``"persistence"`` (the
            weather of the same minutes yesterday; the gains' schedules and the tariff are
            known either way). Defaults to ``"perfect"``.
        margin_c: the plan keeps the zones this far below the band's top, room for the
            airflow to overshoot a plan that rides the edge. Defaults to ``None``: ``0.3``
            acting once per step (on/off held for 15 minutes swings a zone by kelvins),
            ``0.0`` acting inside it (the smallest of 0.3 / 0.1 / 0.05 / 0 K that held the
            July validation week at θ ≤ 0.1 % with both forecasts on both presets,
            ``benchmarks/mpc_margin.py``; without faults: behind FTF under faults 0.3 K
            holds the band far better, docs/controllers.md).
        slack_usd_per_k: the price of leaving the band in the plan (it is soft, so a wrong
            reading never makes the program infeasible), $ per K and step. Defaults to ``10.0``.
        guard_c: the step it plays must be predicted to end this far inside the band, room
            for a forecast that misses. Defaults to ``None``: ``0.0`` with perfect forecasts,
            ``0.15`` with persistence.
        act_minutes: how often it acts, minutes, a divisor of the control step; ``None``
            once per control step. Defaults to ``None``.
    """

    horizon_hours: float = 12.0
    forecast: str = "perfect"
    margin_c: float | None = None
    slack_usd_per_k: float = 10.0
    guard_c: float | None = None
    act_minutes: int | None = None

    def __post_init__(self):
        if self.forecast not in FORECASTS:
            raise ValueError(
                f"MPCConfig forecast must be one of {FORECASTS}, got {self.forecast!r}"
            )
        if self.guard_c is None:
            object.__setattr__(self, "guard_c", 0.0 if self.forecast == "perfect" else 0.15)
        if self.margin_c is None:
            object.__setattr__(self, "margin_c", 0.3 if self.act_minutes is None else 0.0)
        if (
            not self.horizon_hours > 0
            or self.margin_c < 0
            or self.slack_usd_per_k <= 0
            or self.guard_c < 0
        ):
            raise ValueError(
                "MPCConfig needs horizon_hours > 0, margin_c >= 0, slack_usd_per_k > 0 and "
                f"guard_c >= 0, got {self.horizon_hours}, {self.margin_c}, "
                f"{self.slack_usd_per_k} and {self.guard_c}"
            )
        if self.act_minutes is not None and (
            int(self.act_minutes) != self.act_minutes or self.act_minutes < 1
        ):
            raise ValueError(
                f"MPCConfig act_minutes must be a positive integer or None, got {self.act_minutes}"
            )


@dataclass(frozen=True)
class SweepSettings:
    """How every cell runs (stored with each cell, so a rerun knows what it may reuse)."""

    replicas: int = 3
    seed: int = 0
    period_start: str = "08-01"
    period_days: int = 31
    backend: str = "rc"
    mpc_forecast: str = MPCConfig.forecast
    mpc_horizon_hours: float = MPCConfig.horizon_hours
    airflow_levels: int = 0  # 0: the preset's, or what the Q-network was trained with
    weather: str = ""  # a weather name or EPW path; "" = Fresno, CA TMY3
    mpc_act_minutes: int = 0  # 0: the MPC acts once per control step (MPCConfig.act_minutes)
    # The closed loop's rule, "field=value,..." as Reanchor.parse reads it; "" = the pair's
    # own (kept in its report, torchrl_hvac.evaluation.pair_rule), else Reanchor().
    reanchor: str = ""
    # The building's meter model for a rule with the meter check, as JSON
    # (MeterModel.as_dict); "" = the RC nameplate. Set per cell from the pair's report.
    meter: str = ""

    def __post_init__(self):
        from torchrl_hvac.transforms.closed_loop import Reanchor

        Reanchor.parse(self.reanchor)  # a bad rule fails here, before any cell runs

    def key(self) -> dict:
        """The settings as cells made under them are keyed: the fields, with those added
        later (``mpc_act_minutes``) only where set, so that older cells stay current, and
        without ``reanchor`` and ``meter``: only the cells behind the closed loop read them,
        and they are keyed on the rule and the model themselves
        (:func:`~torchrl_hvac.evaluation.sweep.cell_jobs`)."""
        fields = asdict(self)
        fields.pop("reanchor")
        fields.pop("meter")
        return {k: v for k, v in fields.items() if k not in ("mpc_act_minutes",) or v}


@dataclass(frozen=True)
class ReproduceBudgets:
    """What ``torchrl-hvac reproduce`` spends where the paper's tables need training.

    Keyword Args:
        dqn_frames: DQN frames per preset (the :data:`TUNED_DQN` recipe, on RC on 64
            buildings, on another backend on 2); ``0`` is the recipe's own: RC
            :data:`RC_DQN`'s ``400_128``, another backend ``DQNConfig.total_frames``
            (``200_000``). Defaults to ``0``.
        replicas: buildings per sweep cell. Defaults to ``SweepSettings.replicas`` (``3``).
        mal_seeds: seeds of the model-assisted table. Defaults to ``3``.
    """

    dqn_frames: int = 0
    replicas: int = SweepSettings.replicas
    mal_seeds: int = 3
