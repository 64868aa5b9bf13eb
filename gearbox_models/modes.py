"""Modes of a gearbox: which shift elements are locked, and what that makes of it.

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
from dataclasses import dataclass, field
from functools import cache, lru_cache

import sympy as sp

from bondgraph import AlgebraicLoopError, CausalityError, Model

from .gearbox import Gearbox
from .kinematics import FREE, GEAR, INPUT_LOCKED, OUTPUT_LOCKED, OVER_CONSTRAINED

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


@cache
def default_gearbox() -> Gearbox:
    """The symbolic thesis' 7-speed (``h1, h2, h3`` and inertias as symbols), the default of every analysis."""
    from .seven_speed import seven_speed_gearbox

    return seven_speed_gearbox(None)


def _gearbox(gearbox: Gearbox | None) -> Gearbox:
    return default_gearbox() if gearbox is None else gearbox


def mode_for(locked: Iterable[str], gearbox: Gearbox | None = None) -> dict[str, str]:
    """The mode dictionary locking ``locked`` and letting every other shift element slip.

    Raises
    ------
    GearboxError
        (a ``ValueError``) for a name that is not a shift element of ``gearbox``.
    """
    return _gearbox(gearbox).mode(locked)


def slip_speed_names(gearbox: Gearbox | None = None) -> tuple[str, ...]:
    """Names of the rows of the slip-speed map ``U``: ``w_<element>`` in order, ``w_out``, ``w_in``."""
    return (*(f"w_{n}" for n in _gearbox(gearbox).element_names), "w_out", "w_in")


def slip_speed_outputs(model: Model, gearbox: Gearbox | None = None) -> list[sp.Expr]:
    """``[w_<element> ..., w_out, w_in]`` as expressions of the model's states [rad/s].

    ``model`` is a derivation of ``gearbox.bond_graph()`` (:meth:`Gearbox.derive`).
    """
    gb = _gearbox(gearbox)
    out = [model.flow(n) for n in gb.element_names]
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
    gearbox
        The gearbox analysed.
    """

    locked: frozenset[str]
    kind: str
    model: Model | None
    reason: str
    gearbox: Gearbox = field(default_factory=default_gearbox)

    @property
    def dof(self) -> int:
        """Degrees of freedom (states) left; 0 when over-constrained."""
        return self.model.n_states if self.model is not None else 0

    def _slips(self) -> list[sp.Expr]:
        return slip_speed_outputs(self.model, self.gearbox)

    @property
    def ratio(self) -> sp.Expr:
        """Overall ratio ``w_in / w_out`` of a gear (in the gearbox's ratio symbols or values)."""
        self._require_gear("ratio")
        slips = self._slips()
        return sp.simplify(slips[-1] / slips[-2])

    @property
    def reflected_inertia(self) -> sp.Expr:
        """Inertia of the whole gearbox reflected to the input shaft [kg m^2] (1-DOF modes)."""
        self._require_gear("reflected_inertia")
        w_in = self._slips()[-1]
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
        for n in self.gearbox.element_names:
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


def analyse_mode(locked: Iterable[str], gearbox: Gearbox | None = None) -> ModeAnalysis:
    """Derive and classify the mode of ``gearbox`` that locks ``locked`` (see the module docstring).

    The gearbox is derived as it is given: its ratio and inertia values where it has them,
    their symbols elsewhere (default: the symbolic thesis' 7-speed).  Cached per gearbox
    value and lock set.
    """
    return _analyse(_gearbox(gearbox), frozenset(locked))


@lru_cache(maxsize=512)
def _analyse(gb: Gearbox, locked: frozenset[str]) -> ModeAnalysis:
    mode = gb.mode(locked)
    try:
        model = gb.bond_graph().derive(mode)
    except CausalityError as exc:
        return ModeAnalysis(locked, OVER_CONSTRAINED, None, f"the locks contradict each other: {exc.one_line()}", gb)
    except AlgebraicLoopError as exc:
        return ModeAnalysis(
            locked, OVER_CONSTRAINED, None,
            f"the locks are redundant, so their reaction torques are statically indeterminate: {exc}", gb,
        )
    slips = slip_speed_outputs(model, gb)
    w_out, w_in = sp.simplify(slips[-2]), sp.simplify(slips[-1])
    if w_in == 0 and w_out == 0:
        return ModeAnalysis(locked, INPUT_LOCKED, model, "input and output are both held at standstill", gb)
    if w_in == 0:
        return ModeAnalysis(locked, INPUT_LOCKED, model, f"the locks hold the input shaft ({gb.input}) at standstill",
                            gb)
    if w_out == 0:
        return ModeAnalysis(locked, OUTPUT_LOCKED, model, f"the locks hold the output ({gb.output}) at standstill", gb)
    if model.n_states == 1:
        return ModeAnalysis(locked, GEAR, model, "one degree of freedom, input and output turning", gb)
    return ModeAnalysis(locked, FREE, model, f"{model.n_states} degrees of freedom remain", gb)
