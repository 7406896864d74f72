"""The component library."""

from .translational import (Accelerate, ConstantForce, Damper, Fixed, Force, ForceSensor, Mass,
                            Position, PrescribedMotion, Rod, SignalForce,
                            PositionSensor, RelativePositionSensor, Spring, SpringDamper)
from .drive import TrapezoidalDrive
from .sensors import Constant, Gain, Ramp, Sine, Step, ThresholdSensor
from .stickslip import Brake, MassWithStopAndFriction, NormalForceStickSlip, SupportFriction
from .contact import HuntCrossleyContact, KelvinVoigtStop
from .friction import Friction, NormalForceFriction
from .hydraulic import AdiabaticGasChamber, HydraulicCylinder, Orifice, PressureSource
from .chevron import ChevronSpring

__all__ = [
    "HuntCrossleyContact", "KelvinVoigtStop", "Friction", "NormalForceFriction",
    "HydraulicCylinder", "Orifice", "AdiabaticGasChamber", "PressureSource", "ChevronSpring",
    "TrapezoidalDrive", "ThresholdSensor", "Constant", "Step", "Ramp", "Sine", "Gain",
    "MassWithStopAndFriction", "SupportFriction", "Brake", "NormalForceStickSlip", "SignalForce",
    "Mass", "Spring", "Damper", "SpringDamper", "Fixed", "Force", "ConstantForce", "Position",
    "PrescribedMotion", "Accelerate", "Rod", "ForceSensor", "PositionSensor", "RelativePositionSensor",
]
