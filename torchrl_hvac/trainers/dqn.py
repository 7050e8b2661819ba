"""The DQN controller, trained by TorchRL's stock ``DQNTrainer`` on fault-free RC buildings.

:func:`make_dqn_trainer` wires stock parts only: the :func:`~torchrl_hvac.transforms.make_env`
stack on a batch of buildings (each episode one day from a random June–September start),
a ``QValueActor`` around the paper's :class:`~torchrl_hvac.modules.QNet`, ``EGreedyModule``,
a ``Collector``, ``DQNLoss`` with ``HardUpdate``, a ``ReplayBuffer`` and
``torchrl.trainers.algorithms.DQNTrainer``. There is no hand-written DQN loop here; what this
module adds is the configuration, a periodic greedy evaluation on a fixed July week (a
trainer hook), atomic checkpoints of the Q-network and, as an option, the MPC's transitions
in the replay buffer before training (:func:`add_demonstrations`).

One frame is one control step (15 simulated minutes): one step of the block-stepped env.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, TensorDictPrioritizedReplayBuffer
from torchrl.data.postprocs import MultiStep
from torchrl.envs import RewardScaling
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate

from torchrl_hvac import _io, keys
from torchrl_hvac.configs import (  # noqa: F401  (COLLECTORS, LOGGERS re-exported)
    COLLECTORS,
    DEMO_START,
    LOGGERS,
    DQNConfig,
)
from torchrl_hvac.envs import Period
from torchrl_hvac.envs.spec import PRESETS, building_name, building_zones
from torchrl_hvac.modules.checkpoint import load_checkpoint, save_checkpoint
from torchrl_hvac.modules.networks import QNet, QNetConfig, seeded
from torchrl_hvac.transforms.pipeline import make_env, zone_columns
from torchrl_hvac.transforms.thermal import ValueShaping

if TYPE_CHECKING:
    from torchrl_hvac.control.values import StateValues


def make_actor(
    env,
    hidden=(50, 100, 200, 400),
    features: str = "paper",
    dueling: bool = False,
    factored: bool = False,
) -> QValueActor:
    """A greedy ``QValueActor`` around a fresh :class:`QNet` sized for ``env`` (built with
    ``features``; a dueling head with ``dueling``; factored over the zones with ``factored``,
    :class:`~torchrl_hvac.configs.QNetConfig` ``zone_columns``)."""
    building = getattr(env, "base_env", env).config
    config = QNetConfig(
        n_observations=env.observation_spec[keys.OBSERVATION].shape[-1],
        n_actions=env.action_spec_unbatched.space.n,
        hidden=tuple(hidden),
        features=features,
        dueling=dueling,
        zone_columns=zone_columns(env, features) if factored else (),
        setpoints_c=building.setpoints_c,
        setpoint_deadband_c=building.setpoint_deadband_c if building.setpoints_c else None,
        control_step_minutes=building.control_step_minutes,
        shared_action=bool(getattr(env, "shared_action", False)),
    )
    return actor_from_qnet(QNet(config), env)


def actor_from_qnet(qnet: QNet, env) -> QValueActor:
    """Wraps a :class:`QNet` in a ``QValueActor`` reading ``"observation"`` of ``env``."""
    wanted = (env.observation_spec[keys.OBSERVATION].shape[-1], env.action_spec_unbatched.space.n)
    have = (qnet.config.n_observations, qnet.config.n_actions)
    if have != wanted:
        raise ValueError(
            f"the Q-network has {have[0]} inputs and {have[1]} actions; the env needs "
            f"{wanted[0]} and {wanted[1]}"
        )
    return QValueActor(qnet, in_keys=[keys.OBSERVATION], spec=env.action_spec_unbatched)


def make_dqn_trainer(config: DQNConfig | None = None, env=None):
    """Builds the stock TorchRL DQN pipeline of this module's docstring.

    Args:
        config: the settings. Defaults to :class:`DQNConfig` ``()``.
        env: the training env; ``None`` builds ``make_env(config.preset, ...)`` on
            ``config.num_envs`` fault-free buildings with random training days.
            Defaults to ``None``.

    Returns:
        A ``torchrl.trainers.algorithms.DQNTrainer``; its ``loss_module.value_network`` is
        the greedy ``QValueActor`` and its ``evaluation`` the :class:`GreedyEvaluation` hook
        (registered when ``config.eval_interval`` > 0). Call ``.train()``.

    Examples:
        >>> from torchrl_hvac.configs import DQNConfig
        >>> from torchrl_hvac.trainers.dqn import make_dqn_trainer
        >>> import tempfile
        >>> from torchrl.trainers.algorithms import DQNTrainer
        >>> cfg = DQNConfig(num_envs=2, total_frames=64, frames_per_batch=32,
        ...                 init_random_frames=0, eval_interval=0, progress=False,
        ...                 logger="none", log_dir=tempfile.mkdtemp())
        >>> trainer = make_dqn_trainer(cfg)
        >>> isinstance(trainer, DQNTrainer)
        True
        >>> trainer.train()
    """
    config = config if config is not None else DQNConfig()
    if env is not None and config.collector != "single":
        raise ValueError(
            f"env= is for collector='single'; the {config.collector!r} collector builds its "
            "envs in its workers"
        )
    if env is None:
        # with worker collectors, this env only gives the specs
        shard = config.num_envs if config.collector == "single" else 1
        env = training_env(config, 0, shard)
    if config.init_qnet is not None:
        start, _ = load_checkpoint(config.init_qnet, kind="qnet")
        actor = actor_from_qnet(start.train(), env)
    else:
        actor = seeded(
            lambda: make_actor(
                env, config.hidden, config.features, config.dueling, config.factored
            ),
            config.seed,
        )
    greedy = EGreedyModule(
        env.action_spec_unbatched,
        eps_init=config.eps_init,
        eps_end=config.eps_end,
        annealing_num_steps=config.eps_frames,
    )
    collector = make_collector(config, env, TensorDictSequential(actor, greedy))
    loss = DQNLoss(
        actor,
        delay_value=True,
        double_dqn=config.double_dqn,
        action_space=env.action_spec_unbatched,
    )
    loss.make_value_estimator(gamma=config.gamma)
    buffer = make_replay_buffer(config)
    if config.demo_days:
        add_demonstrations(config, buffer)
    logger = _make_logger(config)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="DQNTrainer is an experimental")
        from torchrl.trainers.algorithms import DQNTrainer

        trainer = DQNTrainer(
            collector=collector,
            total_frames=config.total_frames,
            frame_skip=1,
            optim_steps_per_batch=config.optim_steps_per_batch,
            loss_module=loss,
            optimizer=torch.optim.Adam(loss.parameters(), lr=config.lr),
            logger=logger,
            # TorchRL's bar draws into logs too: like every bar here, only on a terminal.
            progress_bar=config.progress and _io.SHOW_PROGRESS and sys.stderr.isatty(),
            seed=config.seed,
            replay_buffer=buffer,
            target_net_updater=(
                SoftUpdate(loss, tau=config.target_tau)
                if config.target_update == "soft"
                else HardUpdate(loss, value_network_update_interval=config.target_update_interval)
            ),
            greedy_module=greedy,
            log_interval=config.frames_per_batch,
            episode_reward_key="episode_reward",  # what the stock RewardSum writes
        )
    trainer.evaluation = GreedyEvaluation(trainer, actor, config, logger)
    if config.eval_interval:
        trainer.register_op("post_steps", trainer.evaluation)
    return trainer


def make_replay_buffer(config: DQNConfig) -> ReplayBuffer:
    """Uniform replay, or prioritized (α = 0.6, β = 0.4, on ``"td_error"``, which
    ``DQNLoss`` writes and the stock trainer feeds back) with ``config.prioritized``."""
    storage = LazyTensorStorage(config.buffer_size)
    if config.prioritized:
        return TensorDictPrioritizedReplayBuffer(
            alpha=0.6, beta=0.4, storage=storage, batch_size=config.batch_size
        )
    return ReplayBuffer(storage=storage, batch_size=config.batch_size)


def add_demonstrations(config: DQNConfig, buffer: ReplayBuffer) -> int:
    """Puts ``config.demo_days`` days of the MPC's transitions in ``buffer``
    (:class:`~torchrl_hvac.configs.DQNConfig` ``demo_days``) and returns how many.

    The MPC (:class:`~torchrl_hvac.control.MPCController`, perfect forecast) drives
    ``config.demo_envs`` buildings of the training env (its observation, airflow levels,
    reward weights and offset) from June 1, with ``config.demo_epsilon`` of its steps acted at
    random (``EGreedyModule``); a stock ``Collector`` steps them a day per batch,
    with the training collector's ``MultiStep``, and TorchRL's ``ReplayBufferTrainer.extend``
    adds each batch as the trainer adds its own.
    """
    from torchrl.trainers import ReplayBufferTrainer

    from torchrl_hvac.control.mpc import mpc_for

    if config.preset not in PRESETS:
        raise ValueError(
            f"the demonstrations' MPC plans on the RC preset of the same name; building "
            f"{building_name(config.preset)!r} has none (train it with demo_days=0)"
        )
    period = Period(start=DEMO_START, days=int(config.demo_days))
    env = _reward_env(config, config.demo_envs, period, config.seed + 20_000)
    policy = mpc_for(env, config.preset, period, airflow_levels=int(config.airflow_levels))
    if config.demo_epsilon > 0:
        epsilon = float(config.demo_epsilon)
        explore = EGreedyModule(env.full_action_spec, eps_init=epsilon, eps_end=epsilon)
        policy = TensorDictSequential(policy, explore)
    day = 24 * 60 // env.base_env.step_minutes * config.demo_envs
    collector = Collector(
        env,
        policy,
        frames_per_batch=day,
        total_frames=day * int(config.demo_days),
        postproc=_n_step(config),
        auto_register_policy_transforms=False,
    )
    adder = ReplayBufferTrainer(buffer, batch_size=None, flatten_tensordicts=True, memmap=False)
    _io.stage(
        config.progress,
        f"{config.demo_days} days of MPC demonstrations on {config.demo_envs} buildings "
        f"({day * int(config.demo_days):,} frames) before training",
        prefix="train-dqn",
    )
    bar = _io.progress_bar(
        total=int(config.demo_days),
        desc=f"MPC demonstrations, {config.demo_envs} buildings",
        unit="day",
        progress=config.progress,
    )
    frames = 0
    try:
        for batch in collector:
            frames += adder.extend(batch).numel()
            bar.update()
    finally:
        bar.close()
        collector.shutdown()
        env.close()  # an EnergyPlus building holds worker processes
    return frames


def training_env(config: DQNConfig, shard: int, num_envs: int):
    """The training env of collector worker ``shard``: ``num_envs`` fault-free buildings on
    random training days, seeded ``config.seed + shard``, rewards offset by
    ``config.reward_offset``."""
    return _reward_env(config, num_envs, "train", config.seed + shard)


def _reward_env(config: DQNConfig, num_envs: int, period, seed: int):
    """``num_envs`` fault-free buildings of ``config`` over ``period``, with its observation,
    levels and reward weights, rewards offset by ``config.reward_offset``."""
    env = make_env(
        config.preset,
        config.backend,
        batch_size=(num_envs,),
        period=period,
        seed=seed,
        **config.env_options(),
    )
    if config.value_shaping:
        building = env.base_env.config
        env.append_transform(
            ValueShaping(
                shadow_prices(config.preset, config.progress).every(building.control_step_minutes),
                cost_weight=building.cost_weight,
                gamma=config.gamma,
                reference_c=building.comfort_high_c,
                scale=config.shaping_scale,
            )
        )
    if config.reward_offset:
        env.append_transform(RewardScaling(loc=config.reward_offset, scale=1.0))
    return env


#: July, the month the shadow prices are solved over (inside the training months). Its
#: time-of-week table is within 0.017 $/K (one zone) and 0.005 $/K (four zones) of the one
#: solved over all of June–September, in 4 s and 1 min instead of 12 s and 17 min.
SHADOW_PRICE_PERIOD = Period(start="07-01", days=31)


_SHADOW_PRICES: dict[str, StateValues] = {}  # preset -> its StateValues, solved once per process


def shadow_prices(preset: str, progress: bool = True) -> StateValues:
    """The bound's shadow prices (:func:`~torchrl_hvac.control.state_values`) of the RC
    preset over :data:`SHADOW_PRICE_PERIOD`, for :class:`ValueShaping`; solved once per
    process (``progress`` says so on stderr when it solves)."""
    if preset not in _SHADOW_PRICES:
        from torchrl_hvac.control.values import state_values
        from torchrl_hvac.envs import make_building

        _io.stage(
            progress,
            f"solving {preset}'s bound over July for the reward shaping's shadow prices (one "
            "zone a few seconds, four zones about a minute)",
            prefix="train-dqn",
        )
        env = make_building(preset, "rc", period=SHADOW_PRICE_PERIOD)
        env.reset()
        _SHADOW_PRICES[preset] = state_values(env)
    return _SHADOW_PRICES[preset]


def _n_step(config: DQNConfig) -> MultiStep | None:
    """n-step targets: the stock ``MultiStep`` rewrites each batch (reward sums, the state n
    steps on, ``"steps_to_next_obs"`` for the estimator's ``gamma ** n``); ``None`` for one
    step."""
    return MultiStep(config.gamma, config.n_steps) if config.n_steps > 1 else None


def make_collector(config: DQNConfig, env, policy):
    """The collector ``config.collector`` names, stepping ``policy``.

    ``"single"`` steps ``env`` here; ``"multi"`` and ``"ray"`` build
    ``config.num_collectors`` envs of :func:`training_env` in their workers (``env`` then only
    gave the specs and is closed). The stock trainer sends the learner's weights, and the
    annealed epsilon, to the workers after every batch.
    """
    common = {
        "frames_per_batch": config.frames_per_batch,
        "total_frames": config.total_frames,
        "init_random_frames": config.init_random_frames,
        "postproc": _n_step(config),
    }
    if config.collector == "single":
        return Collector(env, policy, auto_register_policy_transforms=False, **common)
    env.close()
    shard = config.num_envs // config.num_collectors
    makers = [partial(training_env, config, i, shard) for i in range(config.num_collectors)]
    if config.collector == "multi":
        from torchrl.collectors import MultiSyncCollector

        return MultiSyncCollector(
            makers, policy, cat_results="stack", auto_register_policy_transforms=False, **common
        )
    from torchrl_hvac.distributed import ClusterError, ray_init_options, require_ray

    require_ray()
    from torchrl.collectors.distributed import RayCollector

    options = ray_init_options(config.ray_address, config.num_collectors)
    try:
        collector = RayCollector(
            makers,
            policy,
            sync=True,
            num_collectors=config.num_collectors,
            ray_init_config=options,
            remote_configs={"num_cpus": 1, "num_gpus": 0},
            collector_kwargs={"auto_register_policy_transforms": False},
            **common,
        )
    except ConnectionError as err:
        raise ClusterError.wrap(options, err) from err
    collector.update_policy_weights_(TensorDict.from_module(policy))
    return collector


def _make_logger(config: DQNConfig):
    if config.logger == "none":
        return None
    if config.logger == "tensorboard":
        try:
            from torchrl.record.loggers.tensorboard import TensorboardLogger
        except ImportError as err:  # pragma: no cover - depends on the install
            raise ValueError("logger='tensorboard' needs the tensorboard package") from err
        return TensorboardLogger(exp_name="dqn", log_dir=str(config.log_dir))
    from torchrl.record.loggers.csv import CSVLogger

    return CSVLogger(exp_name="dqn", log_dir=str(config.log_dir))


@torch.no_grad()
def greedy_kpis(actor, env, steps: int) -> dict:
    """Runs ``actor`` greedily for ``steps`` control steps; θ per zone (%), cost ($), energy."""
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        trajectory = env.rollout(steps, actor, break_when_any_done=False)
    last = trajectory[..., -1].get("next")
    minutes = last.get(keys.KPI_MINUTES).double()
    theta = 100.0 * last.get(keys.KPI_VIOLATION_MINUTES).double() / minutes
    return {
        "return": trajectory.get(("next", keys.REWARD)).double().sum(-2).mean().item(),
        "theta": theta.reshape(-1, theta.shape[-1]).mean(0).tolist(),
        "cost": last.get(keys.KPI_COST).double().mean().item(),
        "energy_kwh": last.get(keys.KPI_ENERGY).double().mean().item(),
    }


class GreedyEvaluation:
    """Trainer hook: every ``eval_interval`` frames, runs the greedy actor on the validation
    week (fault-free), logs ``eval/*`` and checkpoints the Q-network (the best so far by
    validation return when ``keep_best``, else the latest) to ``log_dir/qnet.pt``."""

    def __init__(self, trainer, actor, config: DQNConfig, logger):
        self.trainer, self.actor, self.config, self.logger = trainer, actor, config, logger
        self.env = make_env(
            config.preset,
            config.backend,
            period=Period(start=config.eval_start, days=config.eval_days),
            seed=config.seed + 10_000,
            **config.env_options(),
        )
        self.steps = config.eval_days * 24 * 60 // self.env.base_env.step_minutes
        self.next_at = config.eval_interval
        self.history: list[dict] = []
        self.best: dict | None = None
        self.best_state: dict | None = None
        self.started = time.perf_counter()

    def __call__(self) -> None:
        frames = self.trainer.collected_frames
        if frames < self.next_at and frames < self.config.total_frames:
            return
        self.next_at = frames + self.config.eval_interval
        result = {"frames": frames, **greedy_kpis(self.actor, self.env, self.steps)}
        self.history.append(result)
        if self.logger is not None:
            for name in ("return", "cost"):
                self.logger.log_scalar(f"eval/{name}", result[name], step=frames)
            theta = sum(result["theta"]) / len(result["theta"])
            self.logger.log_scalar("eval/theta_mean", theta, step=frames)
        improved = self.best is None or result["return"] > self.best["return"]
        if improved or not self.config.keep_best:
            self.best = result
            self.best_state = {k: v.clone() for k, v in qnet_of(self.actor).state_dict().items()}
            self.save(result)
        _io.stage(self.config.progress, self.progress_line(result), prefix="train-dqn")

    def progress_line(self, result: dict) -> str:
        """Where training stands after evaluation ``result``: frames, minutes so far and
        left at this pace, the validation return and the best one."""
        frames, total = result["frames"], self.config.total_frames
        minutes = (time.perf_counter() - self.started) / 60
        left = minutes * max(total - frames, 0) / max(frames, 1)
        best = self.best
        return (
            f"frame {frames:,} of {total:,} ({100 * frames / total:.0f} %), {minutes:.1f} min "
            f"so far, ~{left:.0f} min left; validation return {result['return']:.5f}, best "
            f"{best['return']:.5f} (frame {best['frames']:,})"
        )

    def save(self, result: dict) -> None:
        """Writes the current Q-network with ``result`` (its evaluation) to ``log_dir``."""
        save_checkpoint(
            self.config.log_dir / "qnet.pt",
            qnet_of(self.actor),
            {"eval": result, **checkpoint_meta(self.config, self.env)},
        )


def qnet_of(actor: QValueActor) -> QNet:
    """The :class:`QNet` inside a ``QValueActor``."""
    for module in actor.modules():
        if isinstance(module, QNet):
            return module
    raise ValueError(f"{type(actor).__name__} holds no QNet")


def checkpoint_meta(config: DQNConfig, env) -> dict:
    """What a Q-network checkpoint records about its training and its env."""
    settings = {
        k: str(v) if isinstance(v, Path) else v
        for k, v in dataclasses.asdict(config).items()
        if k != "log_dir"
    }
    settings["hidden"] = list(config.hidden)
    return {"preset": config.preset, "n_zones": env.base_env.n_zones, "dqn": settings}


@dataclass
class DQNResult:
    """What :func:`train_dqn` returns."""

    actor: QValueActor
    metrics: dict


def train_dqn(config: DQNConfig | None = None) -> DQNResult:
    """Builds the trainer, trains, evaluates greedily and writes ``log_dir/qnet.pt``.

    Returns:
        A :class:`DQNResult`, the greedy actor (the best by validation return with
        ``keep_best``) and its metrics, ``eval`` (the periodic evaluations), ``picked`` (the
        evaluation that kept it, or ``None``), ``final`` (the kept network's, rerun on the
        validation week from a fresh start state, so its return differs from the picking one a
        little), ``wall_time_s`` and ``frames``.
    """
    config = config if config is not None else DQNConfig()
    started = time.perf_counter()
    trainer = make_dqn_trainer(config)
    actor = trainer.loss_module.value_network
    trainer.train()
    evaluation = trainer.evaluation
    if config.keep_best and evaluation.best_state is not None:
        qnet_of(actor).load_state_dict(evaluation.best_state)
    final = {
        "frames": trainer.collected_frames,
        **greedy_kpis(actor, evaluation.env, evaluation.steps),
    }
    if evaluation.best is not None and config.keep_best:
        final["frames"] = evaluation.best["frames"]
    evaluation.save(final)
    metrics = {
        "eval": evaluation.history,
        "picked": evaluation.best if config.keep_best else None,
        "final": final,
        "frames": trainer.collected_frames,
        "wall_time_s": time.perf_counter() - started,
    }
    return DQNResult(actor=actor, metrics=metrics)


def qnet_env_options(qnet: torch.nn.Module, preset) -> dict:
    """The observation, the airflow levels (or setpoints and their loop's deadband), the
    control step and whether every zone shares one action, as the Q-network was trained with,
    as :func:`~torchrl_hvac.transforms.make_env` options for ``preset`` (a checkpoint from
    before they were recorded observes the paper's state on the building's own step and
    deadband, one action per joint setting)."""
    config = qnet.config
    n_zones = building_zones(preset)
    shared = bool(getattr(config, "shared_action", False))
    digits = 1 if shared else n_zones  # one action for every zone, or a digit per zone
    levels = round(config.n_actions ** (1.0 / digits))
    setpoints = tuple(getattr(config, "setpoints_c", ()))
    if levels**digits != config.n_actions or (setpoints and len(setpoints) != levels):
        raise ValueError(
            f"the Q-network has {config.n_actions} actions, which is no number of "
            f"{'setpoints' if setpoints else 'airflow levels'} for {building_name(preset)}'s "
            f"{n_zones} zones"
        )
    features = getattr(config, "features", "paper")
    step = getattr(config, "control_step_minutes", None)
    options = {"features": features, **({"shared_action": True} if shared else {})}
    if step is not None:
        options["control_step_minutes"] = step
    if setpoints:
        deadband = getattr(config, "setpoint_deadband_c", None)
        if deadband is not None:
            options["setpoint_deadband_c"] = deadband
        return {**options, "setpoints_c": setpoints}
    return {**options, "airflow_levels": levels}
