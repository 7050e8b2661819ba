"""
Fault tolerance on your own building
====================================

From an EnergyPlus reference building to a trained predictor and selector and an FTF
evaluation under sensor faults, with nothing of the presets: a
:class:`~torchrl_hvac.envs.BuildingSpec` says what the building is, and every function that
takes a preset name takes it. The budgets are tiny so that the page builds in about two
minutes; the full budgets are the same commands with a spec file in place of the preset::

    torchrl-hvac pretrain --preset small_office.json --out models    # predictor, selector
    torchrl-hvac train-dqn --preset small_office.json --out runs/dqn
    torchrl-hvac evaluate --controller dqn,ftf --preset small_office.json \\
        --models models --qnet runs/dqn/qnet.pt --faults iid --x 0.4
"""

# %%
# The building
# ------------
# The DOE small office from ``pyenergyplus.dataset``, two of its five zones read and
# controlled through their cooling setpoints (level 0: 26 °C, level 1: 22 °C). The spec is
# plain data: it goes to a JSON file for the command line, and every run builds the building
# again for its own period, weather, seed and batch.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hvac import keys
from torchrl_hvac.envs import BuildingSpec, Period
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.trainers.dqn import DQNConfig, actor_from_qnet, train_dqn
from torchrl_hvac.trainers.pretrain import pretrain
from torchrl_hvac.transforms import IIDFault, make_env

office = BuildingSpec(
    name="small_office",
    backend="energyplus",
    model="small_office",  # a name of pyenergyplus.dataset.ref_models, or a path
    options={
        "zones": ["Core_ZN", "Perimeter_ZN_1"],
        "actuation": "setpoint",
        "setpoints_c": [26.0, 22.0],
    },
)
work = Path(tempfile.mkdtemp())
spec_file = office.to_json(work / "small_office.json")
print(spec_file.read_text())

# %%
# Predictor and selector
# ----------------------
# :func:`~torchrl_hvac.trainers.pretrain.pretrain` collects ON-OFF data on the building
# (here 2 July days instead of the paper's 8), trains the predictor and the selector, writes
# ``small_office_predictor.pt`` and ``small_office_selector.pt`` and measures them on an
# August day the training never saw. The pair is trained for the closed-loop history (the
# default, :mod:`torchrl_hvac.transforms.closed_loop`): the predictor on clean windows, the
# selector on the windows the closed loop visits when most readings are faulty; in between,
# the predictor is fine-tuned on its own free runs (here 50 steps instead of 300), the runs a
# zone's estimate makes while its readings are rejected.
report = pretrain(office, work / "models", days=2, eval_days=1, selector_epochs=3,
                  predictor_epochs=20, free_run_steps=50, progress=False)
def rounded(values, digits=3):
    return [round(v, digits) for v in values]


predictor = report["predictor"]
print("predictor RMSE, clean August day (K):", rounded(predictor["rmse_clean"]))
print("repeating the last reading (K):      ", rounded(predictor["rmse_last_reading"]))
print("closed-loop estimate under IID p = 0.3, RMSE (K):",
      rounded(report["selector"]["iid_p0.3"]["estimate_rmse"]))

# %%
# A controller
# ------------
# The stock TorchRL DQN trained on the building itself, from the spec file (``preset`` takes
# the path). A few thousand control steps learn little; the full budget is ``train-dqn``'s
# 200,000.
result = train_dqn(DQNConfig(preset=str(spec_file), num_envs=1, total_frames=1536,
                          frames_per_batch=64, init_random_frames=256, eps_frames=768,
                          eval_interval=0, log_dir=work / "dqn", logger="none",
                          progress=False))
print(result.metrics["frames"], "frames")
parts = LearnedParts(
    qnet=work / "dqn" / "qnet.pt",
    predictor=work / "models" / "small_office_predictor.pt",
    selector=work / "models" / "small_office_selector.pt",
)

# %%
# DQN against FTF under faults
# ----------------------------
# Two August days, IID faults with p₁ = 0.4 on every zone: the DQN on the raw sensor, and the
# same DQN behind the predictor and the selector.
days = Period("08-02", 2)
for controller in ("dqn", "ftf"):
    out = evaluate(controller, office, [IIDFault(0.4)], parts=parts, replicas=1,
                   period=days, progress=False)
    theta = rounded(out["theta"], 2)
    print(f"{controller}: θ per zone {theta} %, cost {out['cost']:.2f} $")

# %%
# What the controller reads
# -------------------------
# The same stack by hand: :func:`~torchrl_hvac.transforms.make_env` on the spec with the
# faults, the predictor and the selector; the DQN acts on the estimate. Zone 1 over the first
# August day: the faulty sensor, the estimate FTF hands the controller, and the truth.
qnet = parts.get("qnet")
env = make_env(office, faults=[IIDFault(0.4)], period=Period("08-02", 1), seed=0,
               predictor=parts.get("predictor"), selector=parts.get("selector"),
               features=qnet.config.features)
with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
    rollout = env.rollout(96, actor_from_qnet(qnet, env))
env.close()
hours = torch.arange(96) * 0.25
fig, ax = plt.subplots(figsize=(8, 3.5))
step = rollout["next"]
ax.plot(hours, step[keys.SENSOR_TEMPERATURE][:, 0], lw=0.6, c="0.6", label="sensor")
ax.plot(hours, step[keys.ESTIMATE_TEMPERATURE][:, 0], lw=1.2, label="FTF estimate")
ax.plot(hours, step[keys.TRUE_TEMPERATURE][:, 0], lw=1.2, ls="--", label="truth")
ax.set(xlabel="hour of August 2", ylabel="Core_ZN (°C)", ylim=(10, 41))
ax.legend(ncol=3, fontsize=8)
fig.tight_layout()
