"""Training: the DQN on TorchRL's stock ``DQNTrainer`` (:mod:`~torchrl_hvac.trainers.dqn`),
the predictor and the selector on ON-OFF windows (:mod:`~torchrl_hvac.trainers.predictor`,
:mod:`~torchrl_hvac.trainers.selector`, :mod:`~torchrl_hvac.trainers.pretrain`), the
predictor's fine-tuning on its own free runs (:mod:`~torchrl_hvac.trainers.free_run`), and
model-assisted learning with the ARX abstract model
(:mod:`~torchrl_hvac.trainers.abstract_model`, :mod:`~torchrl_hvac.trainers.model_assisted`).

Import from the submodules (``from torchrl_hvac.trainers.dqn import train_dqn``): each pulls
in only what it trains.
"""
