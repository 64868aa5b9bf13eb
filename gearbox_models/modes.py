"""Modes of the 7-speed gearbox: which shift elements are locked, and what that makes of it.

A mode is a set of locked shift elements.  Deriving it re-runs causality: each lock is a
zero-flow source, which moves inertias into derivative causality.  The result is
classified, never returned as nonsense:

``gear``
    one degree of freedom, input and output both turning: a transmission ratio;
``free``
    more than one degree of freedom (neutral, or a shift in progress);
``input locked`` / ``output locked``
    the locks hold the input (turbine) or the output (wheels) at standstill;
``over-constrained``
    the locks contradict each other or are redundant (no causal assignment exists, or the
    reaction torques are statically indeterminate): a tie-up.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache

import sympy as sp

from bondgraph import AlgebraicLoopError, BondGraph, CausalityError, Model

from .seven_speed import SHIFT_ELEMENTS, seven_speed
from .shift_elements import LOCKED, SLIPPING

__all__ = [
    "FREE",
    "GEAR",
    "INPUT_LOCKED",
    "OUTPUT_LOCKED",
    "OVER_CONSTRAINED",
    "ModeAnalysis",
    "analyse_mode",
    "default_gearbox",
    "mode_for",
    "slip_speed_names",
    "slip_speed_outputs",
]

GEAR = "gear"
FREE = "free"
INPUT_LOCKED = "input locked"
OUTPUT_LOCKED = "output locked"
OVER_CONSTRAINED = "over-constrained"


@cache
def default_gearbox() -> BondGraph:
    """The symbolic 7-speed gearbox (``h1, h2, h3`` and inertias as symbols), built once."""
    return seven_speed()


def mode_for(locked: Iterable[str]) -> dict[str, str]:
    """The mode dictionary locking ``locked`` and letting every other shift element slip.

    Raises
    ------
    ValueError
        For a name that is not a shift element.
    """
    locked = set(locked)
    unknown = sorted(locked - set(SHIFT_ELEMENTS))
    if unknown:
        raise ValueError(f"unknown shift element(s) {unknown}; the shift elements are {list(SHIFT_ELEMENTS)}")
    return {n: (LOCKED if n in locked else SLIPPING) for n in SHIFT_ELEMENTS}


def slip_speed_names() -> tuple[str, ...]:
    """Names of the rows of the slip-speed map ``U`` (thesis order)."""
    return (*(f"w_{n}" for n in SHIFT_ELEMENTS), "w_out", "w_in")


def slip_speed_outputs(model: Model) -> list[sp.Expr]:
    """``[w_Cl1, ..., w_Br2, w_out, w_in]`` as expressions of the model's states [rad/s]."""
    out = [model.flow(n) for n in SHIFT_ELEMENTS]
    out.append(model.flow("T_out"))
    out.append(-model.flow("T_in"))
    return out


@dataclass(frozen=True, eq=False)
class ModeAnalysis:
    """What a set of locked elements makes of the gearbox.

    Attributes
    ----------
    locked
        The locked shift elements.
    kind
        One of ``gear``, ``free``, ``input locked``, ``output locked``, ``over-constrained``.
    model
        The derived model (``None`` when over-constrained).
    reason
        One sentence explaining the classification.
    """

    locked: frozenset[str]
    kind: str
    model: Model | None
    reason: str

    @property
    def dof(self) -> int:
        """Degrees of freedom (states) left; 0 when over-constrained."""
        return self.model.n_states if self.model is not None else 0

    @property
    def ratio(self) -> sp.Expr:
        """Overall ratio ``w_in / w_out`` of a gear (symbolic in ``h1, h2, h3``)."""
        self._require_gear("ratio")
        w_in, w_out = slip_speed_outputs(self.model)[-1], slip_speed_outputs(self.model)[-2]
        return sp.simplify(w_in / w_out)

    @property
    def reflected_inertia(self) -> sp.Expr:
        """Inertia of the whole gearbox reflected to the input shaft [kg m^2] (1-DOF modes)."""
        self._require_gear("reflected_inertia")
        w_in = slip_speed_outputs(self.model)[-1]
        x = self.model.states[0]
        scale = sp.diff(w_in, x)  # w_in = scale * x
        return sp.simplify(self.model.mass_matrix[0, 0] / scale**2)

    def static_torques(self) -> dict[str, sp.Expr]:
        """Torque carried by each locked element per unit input torque, quasi-statically.

        Lossless and unaccelerated: ``dx/dt = 0``, ``tau_in = 1``, ``tau_out = ratio`` and
        every slipping element carrying no torque.
        """
        self._require_gear("static_torques")
        m = self.model
        sub = dict.fromkeys(m.state_derivatives, 0)
        sub.update(dict.fromkeys(m.inputs, 0))
        sub[sp.Symbol("tau_in")] = 1
        sub[sp.Symbol("tau_out")] = self.ratio
        out = {}
        for n in SHIFT_ELEMENTS:
            if n in self.locked:
                b = m.graph.bonds_of(n)[0]
                out[n] = sp.simplify(m.implicit_outputs[("e", b.name)].xreplace(sub))
        return out

    def _require_gear(self, what: str) -> None:
        if self.kind != GEAR:
            raise ValueError(
                f"{what} is defined for a gear; locking {sorted(self.locked)} gives a mode that is "
                f"{self.kind} ({self.reason})"
            )


def analyse_mode(locked: Iterable[str], graph: BondGraph | None = None) -> ModeAnalysis:
    """Derive and classify the mode that locks ``locked`` (see the module docstring)."""
    graph = graph or default_gearbox()
    locked = frozenset(locked)
    mode = mode_for(locked)
    try:
        model = graph.derive(mode)
    except CausalityError as exc:
        return ModeAnalysis(locked, OVER_CONSTRAINED, None, f"the locks contradict each other: {exc.one_line()}")
    except AlgebraicLoopError as exc:
        return ModeAnalysis(
            locked, OVER_CONSTRAINED, None,
            f"the locks are redundant, so their reaction torques are statically indeterminate: {exc}",
        )
    slips = slip_speed_outputs(model)
    w_out, w_in = sp.simplify(slips[-2]), sp.simplify(slips[-1])
    if w_in == 0 and w_out == 0:
        return ModeAnalysis(locked, INPUT_LOCKED, model, "input and output are both held at standstill")
    if w_in == 0:
        return ModeAnalysis(locked, INPUT_LOCKED, model, "the locks hold the input shaft (R3) at standstill")
    if w_out == 0:
        return ModeAnalysis(locked, OUTPUT_LOCKED, model, "the locks hold the output (R2) at standstill")
    if model.n_states == 1:
        return ModeAnalysis(locked, GEAR, model, "one degree of freedom, input and output turning")
    return ModeAnalysis(locked, FREE, model, f"{model.n_states} degrees of freedom remain")
