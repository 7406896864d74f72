"""cedecouple: dynamics of collision-decoupling robot end-effectors.

An acausal component-modelling framework: wire components into a :class:`System`,
compile it into a :class:`Model` (CasADi functions with symbolic parameters), simulate it
into a :class:`Result`. ``cedecouple.load(path)`` reads a YAML system;
``Model.sensitivities``, ``Model.sweep`` and ``cedecouple.analysis.optimize`` analyse it.
"""

from .core.component import Component, Event, Mode, Option, Parameter, State, Transition, Variable
from .errors import (CedecoupleError, ModelError, ParameterError, PortConnectionError,
                     SimulationError, StructuralSingularityError, UnknownNameError,
                     WellPosednessError)
from .model import Model
from .simulate.result import Result
from .simulate.inputs import rate_of
from .core.system import System
from . import library
from .io.yamlio import load
from .analysis.optimize import Scenario, optimize  # noqa: E402  (the function shadows the module name)

__version__ = "0.1.0"

__all__ = [
    "System", "Component", "Parameter", "Option", "Variable", "State", "Event", "Mode",
    "Transition", "Model",
    "Result", "library", "CedecoupleError", "ModelError", "ParameterError",
    "PortConnectionError", "SimulationError", "StructuralSingularityError",
    "WellPosednessError", "UnknownNameError", "load", "optimize", "Scenario", "rate_of",
    "__version__",
]
