"""TensorDict transforms: sensor faults and attacks, history, estimates, joint action, the stack."""

from torchrl_hvac.transforms.actions import JointAction
from torchrl_hvac.transforms.attacks import (
    AdversarialAttack,
    HoldAttack,
    RampAttack,
    ReplayAttack,
)
from torchrl_hvac.transforms.closed_loop import ClosedLoopEstimate
from torchrl_hvac.transforms.faults import (
    BiasFault,
    ContinuousFault,
    DriftFault,
    DropoutFault,
    FaultModel,
    IIDFault,
    SensorFault,
    SpoofFault,
    StuckFault,
)
from torchrl_hvac.transforms.filters import HampelEstimate
from torchrl_hvac.transforms.history import DropMinuteSeries, SensorHistory
from torchrl_hvac.transforms.meter import MeterCheck, MeterModel
from torchrl_hvac.transforms.pipeline import HVACEnv, make_env
from torchrl_hvac.transforms.predictor import TemperaturePredictor
from torchrl_hvac.transforms.selector import ProposalSelector, SensorEstimate
from torchrl_hvac.transforms.thermal import MassEstimate, ValueShaping

__all__ = [
    "AdversarialAttack",
    "BiasFault",
    "ClosedLoopEstimate",
    "ContinuousFault",
    "DriftFault",
    "DropMinuteSeries",
    "DropoutFault",
    "FaultModel",
    "HVACEnv",
    "HampelEstimate",
    "HoldAttack",
    "IIDFault",
    "JointAction",
    "MassEstimate",
    "MeterCheck",
    "MeterModel",
    "ProposalSelector",
    "RampAttack",
    "ReplayAttack",
    "SensorEstimate",
    "SensorFault",
    "SensorHistory",
    "SpoofFault",
    "StuckFault",
    "TemperaturePredictor",
    "ValueShaping",
    "make_env",
]
