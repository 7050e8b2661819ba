"""
Train the fault-tolerant controller
===================================

Collect ON-OFF data, train the predictor and the selector, train the DQN with TorchRL's stock
trainer, then evaluate DQN against FTF (the same DQN behind the predictor and the selector)
under IID sensor faults. The budgets here are tiny so the page builds in a minute; the full
budgets are one command each::

    torchrl-hvac pretrain --preset single_zone --out models   # predictor + selector, ~5 min
    torchrl-hvac train-dqn --preset single_zone --out runs/dqn  # the paper's DQN, ~5 min
    make pretrained-dqn pretrained    # the shipped ones: the tuned DQN, then the pair beside it
    torchrl-hvac reproduce --out results/rc                     # every table of the paper
"""

# %%
# Data: one day of the ON-OFF thermostat, cut into (history, label) windows.
import tempfile

import matplotlib.pyplot as plt

from torchrl_hvac import pretrained
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.modules import OnOffController, PredictorConfig, SelectorConfig
from torchrl_hvac.trainers.data import collect, windows
from torchrl_hvac.trainers.dqn import DQNConfig, train_dqn
from torchrl_hvac.trainers.predictor import PredictorTrainingConfig, train_predictor
from torchrl_hvac.trainers.selector import SelectorTrainingConfig, train_selector
from torchrl_hvac.transforms import IIDFault

env = make_building("single_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
samples = windows(collect(env, OnOffController(1), 1440, progress=False))
print(samples)

# %%
# The predictor and the selector (a few epochs each).
predictor = train_predictor(
    samples,
    PredictorTrainingConfig(network=PredictorConfig(n_zones=1), epochs=3, progress=False),
)
selector = train_selector(
    samples,
    SelectorTrainingConfig(network=SelectorConfig(n_zones=1), epochs=1, progress=False),
    predictor=predictor.net,
)
print(predictor.metrics["val/rmse_clean"], selector.metrics["val/accuracy"][-1])

# %%
# The DQN: ``make_dqn_trainer`` assembles a stock TorchRL ``DQNTrainer`` (collector, replay
# buffer, ``DQNLoss``, target updates); ``train_dqn`` runs it. A few hundred frames here.
with tempfile.TemporaryDirectory() as scratch:
    result = train_dqn(
        DQNConfig(preset="single_zone", num_envs=8, total_frames=768, init_random_frames=0,
                  eps_frames=384, eval_interval=0, eval_days=1, log_dir=scratch,
                  logger="none", progress=False)
    )
print(result.metrics["frames"])

# %%
# Evaluation: a tiny budget trains nothing useful, so the comparison uses the shipped weights
# (the tuned five-level DQN and the pair trained on a mix of policies with it; the shipped DQN
# observes the tariff, and ``evaluate`` builds the env its checkpoint records). One August day,
# two buildings per controller.
parts = LearnedParts(**{p: pretrained.load("single_zone", p) for p in pretrained.PARTS})
theta = {}
for p1 in (0.0, 0.4):
    faults = [IIDFault(p1)] if p1 else []
    for controller in ("dqn", "ftf"):
        out = evaluate(controller, "single_zone", faults, parts=parts, replicas=2,
                       period=Period("08-01", 1))
        theta[controller, p1] = out["theta_mean"]
print(theta)

fig, ax = plt.subplots(figsize=(6, 3.5))
for i, controller in enumerate(("dqn", "ftf")):
    heights = [theta[controller, p] for p in (0.0, 0.4)]
    bars = ax.bar([x + 0.35 * i for x in range(2)], heights, width=0.35,
                  label=controller.upper())
    ax.bar_label(bars, fmt="%.2f %%", fontsize=8)  # zero-height bars show their value too
ax.margins(y=0.15)
ax.set(xticks=[0.17, 1.17], xticklabels=["p₁ = 0", "p₁ = 0.4"],
       ylabel="θ: minutes outside 19–24 °C (%)")
ax.legend()
fig.tight_layout()
