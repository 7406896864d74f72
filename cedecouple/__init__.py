"""cedecouple: dynamics of collision-decoupling robot end-effectors.

An acausal component-modelling framework: wire components into a :class:`System`,
compile it into a :class:`Model` (CasADi functions with symbolic parameters), simulate it
into a :class:`Result`.
"""

from .component import Component, Event, Option, Parameter, State, Variable
from .errors import (CedecoupleError, ModelError, ParameterError, PortConnectionError,
                     SimulationError, StructuralSingularityError, WellPosednessError)
from .model import Model
from .result import Result
from .system import System
from . import library
from .yamlio import load

__version__ = "0.1.0"

__all__ = [
    "System", "Component", "Parameter", "Option", "Variable", "State", "Event", "Model",
    "Result", "library", "CedecoupleError", "ModelError", "ParameterError",
    "PortConnectionError", "SimulationError", "StructuralSingularityError",
    "WellPosednessError", "load", "__version__",
]
