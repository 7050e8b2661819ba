"""Networks and rule-based policies, as TensorDictModules."""

from torchrl_hvac.modules.rules import ConstantController, OnOffController

__all__ = ["ConstantController", "OnOffController"]
