"""Networks and rule-based policies, as TensorDictModules."""

from torchrl_hvac.modules.onoff import OnOffController

__all__ = ["OnOffController"]
