"""
Compose a fault-tolerant env
============================

Start from a building, add sensor faults one by one and look at what the sensors read against
the truth; then add the history, the predictor and the selector, and run a stock TorchRL
collector on the result.
"""

# %%
# A building
# ----------
# One env step is one control step of 15 simulated minutes; the step's minutes come along
# under ``"minutes"``. ``step_minutes=1`` gives the per-minute env the ON-OFF thermostat needs.
# The sensors read the truth until a fault model says otherwise.
import matplotlib.pyplot as plt
import torch
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv

from torchrl_hvac import keys, pretrained
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController
from torchrl_hvac.transforms import ContinuousFault, IIDFault, SensorFault, make_env

day = Period("08-01", 1)
building = make_building("four_zone", period=day, seed=0)
td = building.reset()
print(td[keys.SENSOR_TEMPERATURE], td[keys.TRUE_TEMPERATURE])

# %%
# Faults, one model at a time
# ---------------------------
# ``IIDFault(p)`` replaces each reading with probability p by a uniform value in 10–40 °C;
# ``ContinuousFault(p, duration)`` starts a fault with probability p that lasts ``duration``
# minutes. A :class:`~torchrl_hvac.transforms.SensorFault` applies them every minute.
faulty = TransformedEnv(
    make_building("four_zone", period=day, seed=0, step_minutes=1),
    SensorFault(IIDFault(0.05), ContinuousFault(0.02, 5), seed=0),
)
rollout = faulty.rollout(480, OnOffController(4))  # the ON-OFF thermostat on raw readings
hours = torch.arange(480) / 60
fig, ax = plt.subplots(figsize=(8, 3.5))
ax.plot(hours, rollout["next", *keys.SENSOR_TEMPERATURE][:, 0], lw=0.8, label="sensor")
ax.plot(hours, rollout["next", *keys.TRUE_TEMPERATURE][:, 0], lw=1.5, label="truth")
faults = rollout["next", *keys.SENSOR_FAULT][:, 0]
ax.scatter(hours[faults], rollout["next", *keys.SENSOR_TEMPERATURE][faults, 0], s=8, c="C3",
           label="faulty reading")
ax.set(xlabel="hour of August 1", ylabel="zone 1 (°C)", ylim=(10, 41))
ax.legend(ncol=3, fontsize=8)
fig.tight_layout()

# %%
# The whole stack
# ---------------
# :func:`~torchrl_hvac.transforms.make_env` adds the 20-minute history (built from the
# per-minute blocks, which it then drops), the predictor and the selector (here the shipped
# weights), the DQN observation and the joint action. What comes out is an ordinary TorchRL
# env.
env = make_env(
    "four_zone",
    faults=[IIDFault(0.2)],
    predictor=pretrained.load("four_zone", "predictor"),
    selector=pretrained.load("four_zone", "selector"),
    period=day,
    seed=0,
)
print(env.observation_spec["observation"])

# %%
# A stock collector runs it (``policy=None`` samples random actions).
collector = Collector(env, policy=None, frames_per_batch=48, total_frames=96)
batches = [batch for batch in collector]
collector.shutdown()
batch = torch.cat(batches)
print(batch.shape, batch["next", "reward"].sum())

# %%
# What the controller is told, against what the sensor read and the truth, at each control step:
fig, ax = plt.subplots(figsize=(8, 3.5))
steps = torch.arange(len(batch)) / 4
ax.plot(steps, batch["next", *keys.SENSOR_TEMPERATURE][:, 0], ".", ms=4, label="sensor")
ax.plot(steps, batch["next", *keys.ESTIMATE_TEMPERATURE][:, 0], lw=1.5, label="estimate")
ax.plot(steps, batch["next", *keys.TRUE_TEMPERATURE][:, 0], lw=1, ls="--", label="truth")
ax.set(xlabel="hour", ylabel="zone 1 (°C)")
ax.legend(fontsize=8)
fig.tight_layout()
