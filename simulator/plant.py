"""The hybrid plant: a switched bond graph as one CasADi integrator per mode.

For each mode (a set of locked switchable elements) the plant is built from the generated
functions of that mode (:mod:`codegen`), never from sympy at run time:

* the friction torque of every slipping element is part of the ODE:
  :math:`\\tau_e = \\sigma_e\\,\\phi_e(|\\omega_e| + \\epsilon, c_e)`, where :math:`\\omega_e` is its
  slip speed, :math:`c_e` its dynamic capacity [N m], :math:`\\phi_e` its friction law and
  :math:`\\sigma_e = \\pm 1` the slip direction, constant while it slips (a slip reversal is an
  event).  The offset :math:`\\epsilon` selects the one-sided limit of the law at zero slip, so
  a Coulomb element that has just broken loose carries its full capacity;
* the power into every one-port element is integrated alongside (energy bookkeeping);
* inputs are interpolated linearly over a step (first-order hold of the actuator output);
* time is normalised: one integrator serves any step length :math:`h`.

Guards, evaluated from the same functions: the slip :math:`\\sigma_e \\omega_e` of slipping
elements (lock-up when it reaches zero, or the element's stick band
:attr:`FrictionSpec.stick_band`) and :math:`|\\tau_e| - c^s_e` of locked elements
(break-loose when the reaction exceeds the static capacity).
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
import sympy as sp

from bondgraph import BondGraph, C, I, OnePort
from codegen.model_cache import cached_mode_functions
from codegen.sx import to_sx

__all__ = [
    "SLIP_EPSILON",
    "FrictionSpec",
    "HybridPlant",
    "IntegrationError",
    "ModePlant",
    "PlantConventionError",
    "Projection",
]

SLIP_EPSILON = 1e-9
"""Offset [rad/s] selecting the one-sided limit of a friction law at zero slip."""


class IntegrationError(RuntimeError):
    """The plant integrator cannot meet its tolerance (a discontinuous right-hand side)."""


class PlantConventionError(ValueError):
    """A switchable element or friction law that breaks the sign convention the plant relies on.

    Attributes
    ----------
    element : str
        The element.
    """

    def __init__(self, element: str, message: str) -> None:
        super().__init__(message)
        self.element = element


CONVENTION = (
    "a switchable element's mode 'slipping' is an effort source whose effort is exactly its torque signal "
    "(e.g. Se('Cl1', effort='tau_Cl1', signals=['tau_Cl1'])), its mode 'locked' a zero flow source (Sf(flow=0)), "
    "and its friction law phi(slip, capacity) >= 0 for slip > 0, capacity >= 0 (a positive torque opposes a "
    "positive slip, so the dissipation tau * slip is never negative)"
)
"""The convention of :class:`HybridPlant` (the plant applies ``tau = sign(slip) * phi(|slip|, capacity)``)."""

_CHECK_SLIPS = (SLIP_EPSILON, 1e-3, 0.1, 1.0, 10.0, 100.0, 1000.0)  # [rad/s]
_CHECK_CAPACITIES = (0.0, 1.0, 100.0, 1e4)  # [N m]


@dataclass(frozen=True)
class FrictionSpec:
    """The friction of one switchable element.

    Attributes
    ----------
    torque
        Friction torque [N m] as a sympy expression in ``slip`` and ``capacity``.
    slip, capacity
        The two symbols of ``torque``.
    static_ratio
        Static over dynamic capacity (lock-up holds while ``|reaction| <= ratio * capacity``).
    stick_band
        Slip speed [rad/s], >= 0, below which the element is stuck when it can hold: a slipping
        element tries to lock when its slip falls to ``stick_band`` (0: when it reaches zero,
        Coulomb and Stribeck) and again at zero slip.  At a lock-up inside the band the speeds
        are projected onto the locked kinematics (:meth:`ModePlant.project`); the kinetic
        energy the projection removes is booked as the element's dissipation.
    """

    torque: sp.Expr
    slip: sp.Symbol
    capacity: sp.Symbol
    static_ratio: float = 1.0
    stick_band: float = 0.0

    @classmethod
    def coulomb(cls, static_ratio: float = 1.0) -> FrictionSpec:
        """Coulomb friction :math:`c\\,\\mathrm{sgn}(\\omega)`."""
        w, c = sp.symbols("w c")
        return cls(c * sp.sign(w), w, c, static_ratio)

    @classmethod
    def from_law(cls, law, static_ratio: float | None = None) -> FrictionSpec:
        """From a law of :mod:`gearbox_models.friction`: its slipping torque and its stick band.

        The torque is ``law.slipping_torque(slip, capacity, backend="sympy")`` (the law itself,
        or for :class:`~gearbox_models.friction.Karnopp` its slip branch: its stick band is the
        plant's locked mode), the band ``law.stick_band`` [rad/s] (a law without these
        attributes: ``law.torque`` and no band).
        """
        w, c = sp.symbols("w c")
        torque = getattr(law, "slipping_torque", law.torque)
        expr = torque(w, c, backend="sympy")  # by name: the law library lives above, with the gearbox
        ratio = static_ratio if static_ratio is not None else float(law.static_capacity(1.0))
        return cls(sp.sympify(expr), w, c, ratio, float(getattr(law, "stick_band", 0.0)))


class HybridPlant:
    """A switched bond graph with friction elements, ready for hybrid simulation.

    Parameters
    ----------
    graph
        The bond graph; its switchable elements must have the modes ``slipping`` (an
        effort source whose effort is the signal ``tau_<name>``) and ``locked``.
    friction
        Element -> :class:`FrictionSpec` for every switchable element.
    parameters
        Values of all parameters of the graph (by name).
    external_inputs
        The signals the controller and the scenario set (e.g. ``pedal``, ``tau_int``,
        ``grade``, or ``tau_in``), in order; every other signal must be a friction torque.
    rtol, atol
        Tolerances of the plant integrator (per step, on states and energy accumulators).
    min_steps
        Dormand-Prince steps per sample to start from (doubled until the tolerance is met).
    compile
        Compile each mode's functions to C (cached on disk by a hash of the source); falls
        back to CasADi's virtual machine when no C compiler is found.
    """

    SLIPPING = "slipping"
    LOCKED = "locked"

    def __init__(
        self,
        graph: BondGraph,
        friction: Mapping[str, FrictionSpec],
        parameters: Mapping[str, float],
        external_inputs: Sequence[str],
        *,
        rtol: float = 1e-9,
        atol: float = 1e-9,
        min_steps: int = 4,
        compile: bool = True,
    ):
        self.graph = graph
        self.elements = tuple(s.name for s in graph.switched)
        missing = [e for e in self.elements if e not in friction]
        if missing:
            raise ValueError(f"no friction law for switchable element(s) {missing}; give one for each")
        self.friction = {e: friction[e] for e in self.elements}
        for e in self.elements:
            _check_modes(e, graph.elements[e])
            _check_friction(e, self.friction[e])
        self.parameters = dict(parameters)
        self.external_inputs = tuple(external_inputs)
        self.rtol, self.atol = rtol, atol
        if min_steps not in _STEP_COUNTS:
            raise ValueError(f"min_steps must be one of {_STEP_COUNTS}, found {min_steps}")
        self.min_steps = min_steps
        self.compile = compile
        self._modes: dict[frozenset[str], ModePlant] = {}
        self.one_ports = tuple(n for n, el in graph.elements.items() if isinstance(el, OnePort))
        self.storage = tuple(n for n, el in graph.elements.items() if isinstance(el, (I, C)))
        self.all_signals = _signals_in_order(graph)
        self.storage_parameter = {n: _number(graph.elements[n].parameter, self.parameters, n) for n in self.storage}
        self.inertias = tuple(n for n in self.storage if isinstance(graph.elements[n], I))
        self.stick_band = np.array([self.friction[e].stick_band for e in self.elements])
        extra = [s for s in self.all_signals if s not in self.external_inputs and s not in self._torque_signals]
        if extra:
            raise ValueError(
                f"signals {extra} are neither external inputs nor friction torques; add them to external_inputs"
            )

    @cached_property
    def _torque_signals(self) -> dict[str, str]:
        """Torque signal -> element: the input of each element's slipping-mode effort source."""
        out = {}
        for e in self.elements:
            law = self.graph.elements[e].modes.get(self.SLIPPING)
            names = [s.name for s in law.signal_symbols()] if law is not None else []
            if law is None or len(names) != 1:
                raise ValueError(
                    f"switchable element {e!r} needs a mode {self.SLIPPING!r} that is an effort source driven by one "
                    f"torque signal; found {law!r}"
                )
            out[names[0]] = e
        return out

    def mode_dict(self, locked: frozenset[str]) -> dict[str, str]:
        """Bond-graph mode for a set of locked elements."""
        return {e: (self.LOCKED if e in locked else self.SLIPPING) for e in self.elements}

    def mode(self, locked: frozenset[str] | set[str]) -> ModePlant:
        """The integrator and guards of the mode that locks ``locked`` (built once, cached)."""
        key = frozenset(locked)
        if key not in self._modes:
            self._modes[key] = ModePlant(self, key)
        return self._modes[key]

    def restart_step_counts(self) -> None:
        """Start every built mode's integrator from its first step count, as in a fresh process.

        Each mode keeps the number of sub-steps that sufficed last (so the next interval starts
        there); within its tolerance the result of a simulation would otherwise depend on what
        ran before on the same (cached) plant.  :meth:`simulator.hybrid.HybridSimulator.run`
        calls this first, so a run's result depends only on its inputs.
        """
        for mode in self._modes.values():
            mode.__dict__.pop("_last_steps", None)


def _check_modes(name: str, element) -> None:
    """Refuse a switchable element whose modes are not the ones the plant applies (:data:`CONVENTION`)."""
    from bondgraph import Se, Sf

    modes = getattr(element, "modes", {})
    slipping, locked = modes.get(HybridPlant.SLIPPING), modes.get(HybridPlant.LOCKED)
    if not isinstance(slipping, Se) or not isinstance(locked, Sf):
        raise PlantConventionError(name, f"switchable element {name!r} has modes {dict(modes)!r}; the plant needs "
                                   f"{CONVENTION}")
    signals = list(slipping.signal_symbols())
    effort = slipping.value
    if len(signals) != 1 or sp.simplify(effort - signals[0]) != 0:
        found = f"effort {effort}" + (f" of signal {signals[0]}" if len(signals) == 1 else f", signals {signals}")
        raise PlantConventionError(
            name, f"switchable element {name!r}: its slipping mode has {found}, but the plant sets the effort to the "
            f"friction torque itself, so it must be exactly one torque signal (write the sign into the friction law "
            f"or the bond orientation, not the effort); convention: {CONVENTION}")
    if sp.sympify(locked.value) != 0:
        raise PlantConventionError(name, f"switchable element {name!r}: its locked mode imposes the flow "
                                   f"{locked.value}, not 0; convention: {CONVENTION}")


def _check_friction(name: str, spec: FrictionSpec) -> None:
    """Refuse a friction law that is negative or not finite on a grid of slips and capacities (it creates energy)."""
    w, c = ca.SX.sym("w"), ca.SX.sym("c")
    law = ca.Function("law", [w, c], [to_sx(spec.torque, {spec.slip: w, spec.capacity: c})])
    for cap in _CHECK_CAPACITIES:
        for slip in _CHECK_SLIPS:
            value = float(law(slip, cap))
            if not (np.isfinite(value) and value >= 0.0):
                raise PlantConventionError(
                    name, f"friction law of {name!r} gives {value:g} N m at slip {slip:g} rad/s and capacity {cap:g} "
                    f"N m ({spec.torque}); it must be finite and >= 0 there: a positive torque opposes a positive "
                    "slip, so tau * slip >= 0 (flip the law's sign)")
    if not (np.isfinite(spec.static_ratio) and spec.static_ratio > 0):
        raise PlantConventionError(name, f"friction of {name!r} has static_ratio {spec.static_ratio!r}; it must be a "
                                   "positive number (static over dynamic capacity)")
    if not (np.isfinite(spec.stick_band) and spec.stick_band >= 0):
        raise PlantConventionError(name, f"friction of {name!r} has stick_band {spec.stick_band!r}; it must be a "
                                   "finite slip speed >= 0 [rad/s]")


def _number(expr: sp.Expr, values: Mapping[str, float], element: str) -> float:
    value = expr.subs({sp.Symbol(k): v for k, v in values.items()})
    if not value.is_number:
        raise ValueError(f"the parameter of {element!r} has no value: {value}; give it in parameters={{...}}")
    return float(value)


def _signals_in_order(graph: BondGraph) -> tuple[str, ...]:
    out: dict[str, None] = {}
    for el in graph.elements.values():
        for s in el.signal_symbols():
            out.setdefault(s.name, None)
    return tuple(out)



class _BufferedFunction:
    """Numeric calls of a CasADi function through its :meth:`casadi.Function.buffer`: numpy in, numpy out.

    The same function evaluated on the same numbers as a plain call, without the ``DM``
    conversions of the arguments and results (which cost several times the evaluation of the
    small generated functions of a mode).  Arguments are copied into the buffer's input arrays;
    the results are fresh flat arrays.  One buffer per thread (a buffer is state); an argument
    of another size than the input (a scalar to broadcast, say) takes the plain call.
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._in_sizes = tuple(fn.numel_in(i) for i in range(fn.n_in()))
        self._vectors = (all(min(fn.size_out(i)) <= 1 for i in range(fn.n_out()))
                         and all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())))
        # a sparse result is written as its nonzeros: their places in the dense vector
        self._places = [None if fn.sparsity_out(i).is_dense() else np.array(fn.sparsity_out(i).find(), dtype=int)
                        for i in range(fn.n_out())]
        self._slots: dict[int, tuple] = {}

    def _slot(self) -> tuple:
        buf, evaluate = self.fn.buffer()
        ins = [np.zeros(n) for n in self._in_sizes]
        outs = [np.zeros(self.fn.nnz_out(i)) for i in range(self.fn.n_out())]
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))
        slot = (buf, evaluate, ins, outs)
        self._slots[threading.get_ident()] = slot
        return slot

    def __call__(self, *args) -> list[np.ndarray]:
        """The results (flat float arrays) at ``args``."""
        if not self._vectors:
            return self._plain(args)
        slot = self._slots.get(threading.get_ident()) or self._slot()
        _, evaluate, ins, outs = slot
        for a, dst in zip(args, ins, strict=True):
            a = np.asarray(a, dtype=float)
            if a.size != dst.size:
                return self._plain(args)
            dst[:] = a.ravel()
        evaluate()
        return [o.copy() if at is None else self._dense(o, at, i)
                for i, (o, at) in enumerate(zip(outs, self._places, strict=True))]

    def _dense(self, nonzeros: np.ndarray, places: np.ndarray, i: int) -> np.ndarray:
        out = np.zeros(self.fn.numel_out(i))
        out[places] = nonzeros
        return out

    def _plain(self, args) -> list[np.ndarray]:
        res = self.fn(*args)
        return [r.full().ravel() for r in (res if isinstance(res, (list, tuple)) else [res])]


class ModePlant:
    r"""One mode of a :class:`HybridPlant`: integrator, guards, outputs, state mapping.

    Attributes
    ----------
    derivative
        :math:`\dot x = f(x, u, c, \sigma)` (CasADi ``SXFunction``: states, external inputs, capacities [N m] and
        slip signs of every switchable element).
    symbolic_outputs
        The outputs ``e(..)``/``f(..)`` of every one-port, same arguments, as a differentiable ``SXFunction``
        (``outputs``, which the simulation calls, may be compiled).
    symbolic_guards
        The guards (locked: :math:`|\tau| - c^s`, slipping: :math:`\sigma\,\omega`), same arguments, differentiable
        (``guards`` may be compiled).
    symbolic_flows
        The flows of every inertia of the plant (``HybridPlant.inertias`` order) from ``(x, u)`` [rad/s, m/s].
    """

    def __init__(self, plant: HybridPlant, locked: frozenset[str]):
        self.plant = plant
        self.locked = locked
        self.slipping = tuple(e for e in plant.elements if e not in locked)
        specs = {}
        for n in plant.one_ports:
            specs[f"e({n})"] = f"e({n})"
            specs[f"f({n})"] = f"f({n})"
        # derived for numbers, not for reading; from the per-user derived-model cache when the same model was derived
        # before by the same code (codegen.model_cache)
        self.fns = cached_mode_functions(plant.graph, plant.mode_dict(locked), specs, plant.parameters,
                                         inputs=list(plant.all_signals), jacobians=False, simplify=False)
        self.state_elements = self.fns.state_elements
        self.n_x = self.fns.n_states
        self._build()

    @cached_property
    def model(self):
        """The derived :class:`bondgraph.Model` of this mode (derived on first use: the plant runs on ``fns``)."""
        return self.plant.graph.derive(self.plant.mode_dict(self.locked), simplify=False)

    # --- symbolic assembly -----------------------------------------------------------------
    _last_steps = 4

    def _build(self) -> None:
        p = self.plant
        nx, ne = self.n_x, len(p.external_inputs)
        x = ca.SX.sym("x", nx)
        u_ext = ca.SX.sym("u", ne)
        cap = ca.SX.sym("cap", len(p.elements))
        sigma = ca.SX.sym("sigma", len(p.elements))
        names = self.fns.output_names
        index = {n: i for i, n in enumerate(names)}
        # slip speeds do not depend on the torques: evaluate the outputs with zero torques first
        u0 = self._assemble_inputs(u_ext, {})
        y0 = self.fns.outputs(x, u0)
        torques = {}
        for k, e in enumerate(p.elements):
            if e in self.locked:
                continue
            spec = p.friction[e]
            slip = y0[index[f"f({e})"]]
            torques[e] = sigma[k] * to_sx(
                spec.torque, {spec.slip: ca.fabs(slip) + SLIP_EPSILON, spec.capacity: cap[k]}
            )
        self._build_kinematics(x, u_ext, y0, index)
        u = self._assemble_inputs(u_ext, torques)
        xdot = self.fns.dynamics(x, u)
        y = self.fns.outputs(x, u)
        power = ca.vertcat(*[y[index[f"e({n})"]] * y[index[f"f({n})"]] for n in p.one_ports])
        guards = []
        for k, e in enumerate(p.elements):
            if e in self.locked:
                guards.append(ca.fabs(y[index[f"e({e})"]]) - p.friction[e].static_ratio * cap[k])
            else:
                guards.append(sigma[k] * y[index[f"f({e})"]])
        self.outputs = ca.Function("outputs", [x, u_ext, cap, sigma], [y], ["x", "u", "cap", "sigma"], ["y"])
        self.guards = ca.Function("guards", [x, u_ext, cap, sigma], [ca.vertcat(*guards)])
        # the symbolic functions stay differentiable (an optimal control problem on this mode needs them:
        # shift_control.optimal_shift); the ``outputs`` and ``guards`` the simulation calls may be replaced by compiled
        # ones (:meth:`_compile`)
        self.symbolic_outputs, self.symbolic_guards = self.outputs, self.guards
        self.output_names = names
        self.output_index = index
        self.derivative = ca.Function("xdot", [x, u_ext, cap, sigma], [xdot], ["x", "u", "cap", "sigma"], ["xdot"])
        self._integrator(x, u_ext, cap, sigma, xdot, power)

    def _build_kinematics(self, x: ca.SX, u_ext: ca.SX, y0: ca.SX, index: Mapping[str, int]) -> None:
        """The inertia flows :math:`v(x, u)` of this mode and their Jacobian :math:`\\partial v/\\partial x`.

        Built once from the generated output function (no sympy at run time); used by
        :meth:`project`.  The flows do not depend on the friction torques.
        """
        p = self.plant
        flows = ca.vertcat(*[y0[index[f"f({n})"]] for n in p.inertias]) if p.inertias else ca.SX(0, 1)
        self._kinematics = ca.Function("kinematics", [x, u_ext], [flows, ca.jacobian(flows, x)])
        self.symbolic_flows = ca.Function("flows", [x, u_ext], [flows], ["x", "u"], ["v"])
        self._inertia_states = np.array(
            [i for i, n in enumerate(self.state_elements) if isinstance(p.graph.elements[n], I)], dtype=int)
        self._masses = np.array([p.storage_parameter[n] for n in p.inertias], dtype=float)

    def _assemble_inputs(self, u_ext: ca.SX, torques: Mapping[str, ca.SX]) -> ca.SX:
        p = self.plant
        parts = []
        for s in p.all_signals:
            if s in p._torque_signals:
                parts.append(torques.get(p._torque_signals[s], ca.SX(0)))
            else:
                parts.append(u_ext[p.external_inputs.index(s)])
        return ca.vertcat(*parts)

    def _integrator(self, x, u_ext, cap, sigma, xdot, power) -> None:
        """Dormand-Prince 5(4) over normalised time ``s in [0, 1]``, states ``[x, E, s]``.

        Inputs are interpolated in ``s``.  :meth:`advance` takes ``N`` equal steps in one
        CasADi call and doubles ``N`` until the embedded error estimate meets the tolerances.
        """
        p = self.plant
        ne, nc = len(p.external_inputs), len(p.elements)
        n_e = len(p.one_ports)
        z = ca.SX.sym("z", self.n_x + n_e + 1)
        par = ca.SX.sym("par", 2 * ne + 2 * nc + nc + 1)
        u0, u1 = par[:ne], par[ne : 2 * ne]
        c0, c1 = par[2 * ne : 2 * ne + nc], par[2 * ne + nc : 2 * ne + 2 * nc]
        sig, h = par[2 * ne + 2 * nc : 2 * ne + 3 * nc], par[-1]
        f = ca.Function("f", [x, u_ext, cap, sigma], [xdot, power])
        s = z[-1]
        xd, pw = f(z[: self.n_x], u0 + (u1 - u0) * s, c0 + (c1 - c0) * s, sig)
        rhs = ca.Function("rhs", [z, par], [ca.vertcat(h * xd, h * pw, 1)])
        ds = ca.SX.sym("ds")
        k = []
        for i in range(7):
            zi = z + ds * sum((_DP_A[i][j] * k[j] for j in range(i)), ca.SX.zeros(z.shape))
            k.append(rhs(zi, par))
        z5 = z + ds * sum(b * kk for b, kk in zip(_DP_B5, k, strict=True))
        err = ds * sum((b5 - b4) * kk for b5, b4, kk in zip(_DP_B5, _DP_B4, k, strict=True))
        scale = p.atol + p.rtol * ca.fmax(ca.fabs(z), ca.fabs(z5))
        key = f"{self.plant.graph.name}|{'+'.join(sorted(self.locked))}".encode()
        tag = "m" + hashlib.sha1(key).hexdigest()[:10]
        self._dp_step = ca.Function(f"{tag}_dp_step", [z, par, ds], [z5, ca.mmax(ca.fabs(err) / scale)])
        self._steppers: dict[int, ca.Function] = {}
        for n in _STEP_COUNTS:
            acc = self._dp_step.mapaccum("acc", n, [0], [0])
            z0, pp = ca.MX.sym("z0", z.numel()), ca.MX.sym("par", par.numel())
            zs, errs = acc(z0, pp, 1.0 / n)
            zf = zs[:, -1]
            u_end, c_end = pp[ne : 2 * ne], pp[2 * ne + nc : 2 * ne + 2 * nc]
            end = (zf[: self.n_x], u_end, c_end, pp[2 * ne + 2 * nc : 2 * ne + 3 * nc])
            self._steppers[n] = ca.Function(
                f"{tag}_steps{n}", [z0, pp], [zf, ca.mmax(errs), self.guards(*end), self.outputs(*end)]
            )
        self.n_energy = n_e
        self.compiled = False
        if self.plant.compile:
            self._compile(tag)
        self._buffered: dict = {}

    def _fast(self, key: int | str) -> _BufferedFunction:
        """The buffered call of stepper ``key`` (a step count) or of ``"guards"``/``"outputs"``."""
        f = self._buffered.get(key)
        if f is None:
            f = self._buffered[key] = _BufferedFunction(self._steppers[key] if isinstance(key, int)
                                                        else getattr(self, key))
        return f

    def _compile(self, tag: str) -> None:
        """Compile steppers, guards and outputs to C (cached on disk); keep SX if no compiler."""
        from codegen import CodegenError, compile_functions

        named = {
            "guards": ca.Function(f"{tag}_guards", self.guards.sx_in(), self.guards.call(self.guards.sx_in())),
            "outputs": ca.Function(f"{tag}_outputs", self.outputs.sx_in(), self.outputs.call(self.outputs.sx_in())),
        }
        funcs = [*self._steppers.values(), *named.values()]
        try:
            lib = compile_functions(funcs, name=f"plant_{tag}")
        except CodegenError as exc:  # no compiler: the SX functions work, only slower
            self.compile_error = str(exc)
            return
        self._steppers = {n: lib[f.name()] for n, f in self._steppers.items()}
        self.guards = lib[named["guards"].name()]
        self.outputs = lib[named["outputs"].name()]
        self.compiled = True

    # --- numeric use -------------------------------------------------------------------------
    def advance(self, x, energy, u0, u1, c0, c1, sigma, h):
        """Integrate over ``h`` seconds; inputs interpolated from ``(u0, c0)`` to ``(u1, c1)``.

        The step count per call is doubled until the error estimate meets the tolerances.
        When it does not with :data:`MAX_STEPS` steps, or stops shrinking at the rate of a
        smooth right-hand side (a kink of a piecewise-linear input such as the engine's
        full-load table, where the step across the kink is only second-order accurate), the
        interval is halved and each half integrated the same way, down to
        ``h / 2**MAX_SPLIT_DEPTH``: the few steps next to a kink become short, the others keep
        their length.

        Returns
        -------
        x, energy, guards, outputs
            End state and energy accumulators, and the guards and outputs at the end (with
            ``u1``, ``c1``), all from one call of the generated function.

        Raises
        ------
        IntegrationError
            If the error estimate stays above tolerance even on the shortest sub-interval.
        """
        return self._advance(np.asarray(x, dtype=float), np.asarray(energy, dtype=float), u0, u1, c0, c1,
                             sigma, h, 0)

    def _advance(self, x, energy, u0, u1, c0, c1, sigma, h, depth):
        out, err = self._doubling(x, energy, u0, u1, c0, c1, sigma, h)
        if err <= 1.0:
            return out
        if depth >= MAX_SPLIT_DEPTH:
            raise IntegrationError(
                f"plant integration did not meet its tolerance over {h:.3g} s in mode "
                f"{'+'.join(sorted(self.locked)) or 'none locked'} (error {err:.3g} of the tolerance, "
                f"{MAX_STEPS} steps on an interval split {MAX_SPLIT_DEPTH} times); the right-hand side is "
                "probably discontinuous there: check the friction laws and input tables for jumps"
            )
        um, cm = 0.5 * (np.asarray(u0) + np.asarray(u1)), 0.5 * (np.asarray(c0) + np.asarray(c1))
        xa, ea, _, _ = self._advance(x, energy, u0, um, c0, cm, sigma, 0.5 * h, depth + 1)
        return self._advance(xa, ea, um, u1, cm, c1, sigma, 0.5 * h, depth + 1)

    def _doubling(self, x, energy, u0, u1, c0, c1, sigma, h):
        """``((x, energy, guards, outputs), error)`` with the step count doubled until the error is <= 1.

        Gives up early (returns an error > 1) when doubling reduces the error by less than a
        factor 4 from 16 steps on: the error of a smooth right-hand side falls by 32 per
        doubling, that of a step across a kink by 4, so more steps over the whole interval
        would not help and halving the interval (:meth:`_advance`) does.
        """
        z0 = np.concatenate([x, energy, [0.0]])
        pvec = np.concatenate([u0, u1, c0, c1, sigma, [h]])
        n = self._last_steps
        previous = np.inf
        while True:
            zf, err, g, y = self._fast(n)(z0, pvec)
            err = float(err[0])
            stalled = n >= 16 and err > 0.25 * previous
            if err <= 1.0 or n >= MAX_STEPS or stalled or not np.isfinite(err):
                break
            previous = err
            n *= 2
        # start the next call from the step count that sufficed, trying fewer now and then
        self._last_steps = max(self.plant.min_steps, n // 2) if err < 0.05 else n
        if not err <= 1.0:
            return None, err if np.isfinite(err) else np.inf
        return (zf[: self.n_x], zf[self.n_x : self.n_x + self.n_energy], g, y), err

    def evaluate_guards(self, x, u, cap, sigma) -> np.ndarray:
        """Guard values (see the module docstring) at one point."""
        return self._fast("guards")(x, u, cap, sigma)[0]

    def evaluate_outputs(self, x, u, cap, sigma) -> np.ndarray:
        """Every element effort and flow at one point, in ``output_names`` order."""
        return self._fast("outputs")(x, u, cap, sigma)[0]

    def flows_of(self, x, u, cap, sigma) -> dict[str, float]:
        """Flow of every storage element (I) and effort of every C, for state mapping."""
        y = self.evaluate_outputs(x, u, cap, sigma)
        out = {}
        for n in self.plant.storage:
            el = self.plant.graph.elements[n]
            key = f"f({n})" if isinstance(el, I) else f"e({n})"
            out[n] = float(y[self.output_index[key]])
        return out

    def inertia_kinematics(self, x, u) -> tuple[np.ndarray, np.ndarray]:
        """Inertia flows :math:`v` [rad/s] (``HybridPlant.inertias`` order), :math:`K = \\partial v/\\partial x_I`.

        ``K`` has one column per inertia state of this mode (:math:`v = K x_I + v_r` for the
        linear kinematics of gear sets, :math:`v_r` from compliance states and flow inputs).
        """
        v, jac = self._kinematics(np.asarray(x, dtype=float), np.asarray(u, dtype=float))
        return v.full().ravel(), jac.full()[:, self._inertia_states]

    def project(self, storage_values: Mapping[str, float], u) -> Projection:
        """This mode's state closest to the storage values in the kinetic-energy metric.

        With :math:`M` the diagonal of inertias [kg m^2], :math:`v^-` the inertia flows before
        the switch (``storage_values``) and :math:`v(x) = K x_I + v_r` the flows of this mode,

        .. math::
            x_I^+ = \\arg\\min_{x_I} \\lVert M^{1/2}(K x_I + v_r - v^-)\\rVert^2
                  = x_I^0 + (K^T M K)^{-1} K^T M \\,(v^- - v(x^0)),

        starting from :math:`x^0` = :meth:`state_from` (the state read from the old speeds);
        compliance states are kept.  The normal equations :math:`K^T M (v^+ - v^-) = 0` say the
        generalized momenta :math:`K^T M v` of this mode are conserved (a plastic impact on the
        new constraint); the kinetic energy removed, :math:`\\tfrac12\\lVert v^- - v^+\\rVert_M^2`
        for linear kinematics, is returned to be booked as dissipation.  When the old speeds
        already satisfy this mode's kinematics to round-off, :math:`x^0` is returned unchanged.

        Parameters
        ----------
        storage_values
            Flow [rad/s] of every inertia and effort [N m] of every compliance (:meth:`flows_of`).
        u
            External inputs (the flows may depend on flow-source inputs).

        Returns
        -------
        Projection
        """
        x0 = self.state_from(storage_values)
        p = self.plant
        if not p.inertias or self._inertia_states.size == 0:
            return Projection(x0, 0.0, 0.0)
        v_old = np.array([storage_values[n] for n in p.inertias], dtype=float)
        v0, K = self.inertia_kinematics(x0, u)
        residual = v_old - v0
        if np.max(np.abs(residual)) <= ROUND_OFF * max(1.0, float(np.max(np.abs(v_old)))):
            return Projection(x0, _kinetic(self._masses, v_old) - _kinetic(self._masses, v0), 0.0)
        w = np.sqrt(self._masses)
        dx = np.linalg.lstsq(w[:, None] * K, w * residual, rcond=None)[0]
        x = x0.copy()
        x[self._inertia_states] += dx
        v_new, _ = self.inertia_kinematics(x, u)
        loss = _kinetic(self._masses, v_old) - _kinetic(self._masses, v_new)
        return Projection(x, loss, float(np.max(np.abs(v_new - v_old))))

    def state_from(self, storage_values: Mapping[str, float]) -> np.ndarray:
        """This mode's state from the flows (I) / displacements (C) of the storage elements."""
        vals = []
        for n in self.state_elements:
            el = self.plant.graph.elements[n]
            v = storage_values[n]
            vals.append(v * self.plant.storage_parameter[n] if isinstance(el, C) else v)
        return np.array(vals, dtype=float)


@dataclass(frozen=True)
class Projection:
    """The state of a new mode projected from the old speeds (:meth:`ModePlant.project`).

    Attributes
    ----------
    state
        The new mode's state.
    energy_loss
        Kinetic energy the projection removed [J] (>= 0 up to round-off for linear kinematics
        without flow inputs): the dissipation of the impact on the new constraint.
    speed_change
        Largest change of an inertia's flow [rad/s].
    """

    state: np.ndarray
    energy_loss: float
    speed_change: float


ROUND_OFF = 64 * np.finfo(float).eps
"""Relative speed mismatch below which :meth:`ModePlant.project` keeps the state read from the old speeds."""


def _kinetic(masses: np.ndarray, v: np.ndarray) -> float:
    """:math:`\\tfrac12 \\sum_i m_i v_i^2` [J]."""
    return 0.5 * float(np.dot(masses, v * v))


_STEP_COUNTS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)
MAX_STEPS = _STEP_COUNTS[-1]
"""Most Dormand-Prince steps of one generated call over an interval."""
MAX_SPLIT_DEPTH = 16
"""How often :meth:`ModePlant.advance` may halve an interval whose error stays above tolerance."""

# Dormand-Prince 5(4) tableau
_DP_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_DP_B5 = [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0]
_DP_B4 = [5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]
