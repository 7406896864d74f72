"""Walking a run's plan step by step, as both differentiations of a run do: the replay
graph (:func:`cedecouple.analysis.sensitivity.build_graph`) and the forward tangents
(:func:`cedecouple.analysis.tangents.run_tangents`)."""

from __future__ import annotations

from ..errors import SimulationError
from ..simulate.plan import ActionStep, CrossingStep, Segment

__all__ = ["walk_plan"]


def walk_plan(plan, walker):
    """Call ``walker.segment``, ``walker.crossing`` or ``walker.action`` with (step
    number, step) for every step of ``plan``, in order; return the walker."""
    for step_no, step in enumerate(plan.steps):
        if isinstance(step, Segment):
            walker.segment(step_no, step)
        elif isinstance(step, CrossingStep):
            walker.crossing(step_no, step)
        elif isinstance(step, ActionStep):
            walker.action(step_no, step)
        else:
            raise SimulationError(f"internal: plan step {step_no} is a {type(step).__name__}")
    return walker
