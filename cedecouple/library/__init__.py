"""The component library."""

from .translational import (ConstantForce, Damper, Fixed, Force, ForceSensor, Mass, Position,
                            PositionSensor, RelativePositionSensor, Spring, SpringDamper)

__all__ = [
    "Mass", "Spring", "Damper", "SpringDamper", "Fixed", "Force", "ConstantForce", "Position",
    "ForceSensor", "PositionSensor", "RelativePositionSensor",
]
