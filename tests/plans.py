"""Shift plans of experiment 6's cases for the controller tests (imported as ``from plans import case_plan``)."""

from __future__ import annotations


def case_plan(from_gear: str, to_gear: str, shift_type, point: int = 0):
    """The plan of the ``from_gear -> to_gear`` shift at the ``point``-th operating point of its type
    (:data:`bondshift.results.POINTS`, the seven-speed)."""
    from bondshift.experiments import plan_for
    from bondshift.results import POINTS, scenario_of

    return plan_for(scenario_of(from_gear, to_gear, POINTS[shift_type][point]))
