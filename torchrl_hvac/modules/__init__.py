"""Networks and rule-based policies, as TensorDictModules."""

from torchrl_hvac.modules.checkpoint import load_checkpoint, save_checkpoint
from torchrl_hvac.modules.networks import (
    PredictorConfig,
    PredictorNet,
    QNet,
    QNetConfig,
    SelectorConfig,
    SelectorNet,
)
from torchrl_hvac.modules.rules import (
    ConstantController,
    OnOffController,
    PrecoolController,
    RandomAirflowController,
)
from torchrl_hvac.modules.setpoints import SetpointTracker

__all__ = [
    "ConstantController",
    "OnOffController",
    "PrecoolController",
    "RandomAirflowController",
    "PredictorConfig",
    "PredictorNet",
    "QNet",
    "QNetConfig",
    "SelectorConfig",
    "SelectorNet",
    "SetpointTracker",
    "load_checkpoint",
    "save_checkpoint",
]
