"""
Model-assisted learning
=======================

Fit the ARX abstract model on a few labelled windows, pre-train the predictor on its synthetic
histories (self-supervised tasks, redirected updating), fine-tune, and compare with labelled
data only. A small network and small budgets here; the paper's table is one command::

    torchrl-hvac reproduce --table mal --backend rc --out results/rc   # ~35 min on 2 cores
"""

# %%
# Labelled data: two ON-OFF days of the four-zone building; the test set is an unseen day.
import matplotlib.pyplot as plt

from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController, PredictorConfig
from torchrl_hvac.trainers.abstract_model import ARXModel
from torchrl_hvac.trainers.data import collect, windows
from torchrl_hvac.trainers.model_assisted import ModelAssistedConfig, ModelAssistedTrainer
from torchrl_hvac.trainers.predictor import predictor_rmse

train_env = make_building("four_zone", period=Period("07-01", 2), seed=0, step_minutes=1)
labelled = windows(collect(train_env, OnOffController(4), 2880, progress=False))
test_env = make_building("four_zone", period=Period("08-01", 1), seed=1, step_minutes=1)
test_trajectory = collect(test_env, OnOffController(4), 1440, progress=False)
test = windows(test_trajectory)

# %%
# The abstract model: per zone T(t+1) = α T(t) + β ṁ(t+1) + γ T_out(t+1) + e, by least squares.
arx = ARXModel(4).fit(labelled[:720])
print("alpha", arx.alpha, "beta", arx.beta, "gamma", arx.gamma)
print(arx.evaluate(test_trajectory))

# %%
# Three strategies at two data sizes, through one trainer.
config = ModelAssistedConfig(
    network=PredictorConfig(n_zones=4, k=20, hidden=(128, 128, 128, 128)),
    fault_p=0.0, ssl_samples=128, ssl_rounds=1, ssl_task_epochs=1, iterations=200,
    distill_steps=200, final_epochs=30, progress=False,
)
sizes = (180, 720)
rmse = {}
for size in sizes:
    trainer = ModelAssistedTrainer(labelled[:size], config)
    for strategy in ("labelled_only", "distillation", "mal"):
        net = trainer.train(strategy).net
        rmse[strategy, size] = predictor_rmse(net, test).mean().item()
print(rmse)

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for strategy in ("labelled_only", "distillation", "mal"):
    ax.plot(sizes, [rmse[strategy, s] for s in sizes], marker="o", label=strategy)
ax.set(xscale="log", xlabel="labelled samples", ylabel="RMSE on the test day (K)")
ax.set_xticks(list(sizes), [str(s) for s in sizes])
ax.minorticks_off()  # the log axis's own minor labels would collide with these
ax.legend()
fig.tight_layout()
