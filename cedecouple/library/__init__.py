"""The component library."""

from .translational import (ConstantForce, Damper, Fixed, Force, ForceSensor, Mass, Position,
                            PrescribedMotion,
                            PositionSensor, RelativePositionSensor, Spring, SpringDamper)
from .drive import TrapezoidalDrive
from .sensors import Constant, ThresholdSensor
from .contact import HuntCrossleyContact, KelvinVoigtStop
from .friction import Friction, NormalForceFriction
from .hydraulic import AdiabaticGasChamber, HydraulicCylinder, Orifice, PressureSource
from .chevron import ChevronSpring

__all__ = [
    "HuntCrossleyContact", "KelvinVoigtStop", "Friction", "NormalForceFriction",
    "HydraulicCylinder", "Orifice", "AdiabaticGasChamber", "PressureSource", "ChevronSpring",
    "TrapezoidalDrive", "ThresholdSensor", "Constant",
    "Mass", "Spring", "Damper", "SpringDamper", "Fixed", "Force", "ConstantForce", "Position",
    "PrescribedMotion", "ForceSensor", "PositionSensor", "RelativePositionSensor",
]
