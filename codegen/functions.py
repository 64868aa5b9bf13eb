"""A derived model (one mode) -> CasADi functions with named inputs and outputs.

:func:`make_functions` translates the explicit dynamics ``xdot = f(x, u, p)`` and an output
map ``y = h(x, u, p)`` once to SX and wraps them, with their Jacobians and (for linear
models) the matrices ``(A, B, C, D)``, in a frozen :class:`ModeFunctions`.  From then on
nothing touches sympy: the simulator and the MPC call CasADi functions only.

Signatures (``p`` is present only when some parameters are left symbolic):

================  ==========================  =============================================
function          inputs                      outputs
================  ==========================  =============================================
``dynamics``      ``x``, ``u`` [, ``p``]      ``xdot``
``outputs``       ``x``, ``u`` [, ``p``]      ``y``
``jacobians``     ``x``, ``u`` [, ``p``]      ``df_dx``, ``df_du``, ``dy_dx``, ``dy_du``
``state_space``   [``p``]                     ``A``, ``B``, ``C``, ``D`` (linear only)
================  ==========================  =============================================

``jacobians`` returns sparse matrices (``.full()`` densifies).  ``state_space`` exists when
the dynamics and the outputs are affine in ``x`` and ``u`` (checked structurally on the
generated SX); its matrices are the Jacobians, so a constant offset (e.g. a constant
source) is not part of ``(A, B, C, D)``, as in :meth:`bondgraph.Model.state_space`.

The explicit dynamics are formed in CasADi from ``M`` and ``f`` (no sympy inversion), and
bond-variable outputs are translated in their implicit form with the state derivatives
bound to the generated ``xdot``: generation never simplifies symbolically.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import casadi as ca
import numpy as np
import sympy as sp

from bondgraph import Model

from .errors import NotLinearError, ParameterError, UnknownSymbolError
from .outputs import OutputSpec, normalize_outputs, resolve_output
from .sx import SXTranslator

__all__ = ["ModeFunctions", "check_parameter_values", "explicit_dynamics", "function_prefix", "make_functions"]

SX = ca.SX


def function_prefix(name: str, mode: Sequence[tuple[str, str]] = ()) -> str:
    """A C identifier naming a model in a mode, e.g. ``clutch_Cl_locked``.

    CasADi function names start with a letter and have no consecutive underscores.
    """
    parts = [name] + [f"{el}_{m}" for el, m in mode]
    out = re.sub(r"_+", "_", re.sub(r"\W", "_", "_".join(parts))).strip("_")
    return out if re.match(r"^[A-Za-z]", out) else f"m_{out}"


def check_parameter_values(
    values: Mapping[sp.Symbol | str, float] | None, known: Sequence[sp.Symbol] | None = None, where: str = ""
) -> dict[str, float]:
    """Parameter values as ``name -> float``, checked.

    Raises
    ------
    ParameterError
        For a value that is not a real finite number or (when ``known`` is given) a name
        that is not a parameter.
    """
    out: dict[str, float] = {}
    problems = []
    for k, v in (values or {}).items():
        name = k.name if isinstance(k, sp.Symbol) else str(k)
        try:
            val = float(v)
        except (TypeError, ValueError):
            problems.append(f"{name}={v!r} is not a number")
            continue
        if not math.isfinite(val):
            problems.append(f"{name}={v!r} is not finite")
            continue
        out[name] = val
    if known is not None:
        names = {s.name for s in known}
        unknown = sorted(set(out) - names)
        if unknown:
            problems.append(f"{unknown} are not parameters{where} (parameters: {sorted(names)})")
    if problems:
        raise ParameterError("invalid parameter values: " + "; ".join(problems))
    return out


def explicit_dynamics(M: SX, f: SX) -> SX:
    """``xdot = M^-1 f`` in CasADi.

    A structurally diagonal ``M`` (every purely-inertial mechanical model) divides row by
    row; a constant ``M`` (parameters frozen) is inverted numerically once; otherwise the
    linear system is solved symbolically (``casadi.solve``), so no sympy inversion or
    simplification is needed.
    """
    n = M.shape[0]
    if n == 0:
        return SX(0, 1)
    rows, cols = M.sparsity().get_triplet()
    if all(r == c for r, c in zip(rows, cols, strict=True)):
        return ca.vertcat(*(f[i] / M[i, i] for i in range(n)))
    if M.is_constant():
        Minv = np.linalg.inv(np.array(ca.DM(M).full(), dtype=float))
        return ca.mtimes(ca.DM(Minv), f)
    return ca.solve(M, f)


def _column(symbols: Sequence[SX]) -> SX:
    return ca.vertcat(*symbols) if symbols else SX(0, 1)


@dataclass(frozen=True, eq=False)
class ModeFunctions:
    """The CasADi functions of one model in one mode (see the module docstring).

    Attributes
    ----------
    name, mode
        Model name and its mode (sorted ``(switched element, mode)`` pairs).
    state_names, input_names, output_names, parameter_names
        Order of the entries of ``x``, ``u``, ``y`` and ``p`` (``p``: the parameters left
        symbolic).
    state_elements
        The storage element each state belongs to (to map states between modes).
    parameter_values
        The parameters frozen to numbers.
    dynamics, outputs, jacobians, state_space
        The functions; ``jacobians`` is ``None`` if not requested and ``state_space`` is
        ``None`` unless the dynamics and the outputs are affine in ``x`` and ``u``.
    is_linear
        Whether dynamics and outputs are affine in ``x`` and ``u``.
    compiled
        ``True`` for functions loaded from a compiled shared library.
    library_path
        That library (``None`` for SX functions).
    """

    name: str
    mode: tuple[tuple[str, str], ...]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    state_elements: tuple[str, ...]
    parameter_values: Mapping[str, float]
    dynamics: ca.Function
    outputs: ca.Function
    jacobians: ca.Function | None
    state_space: ca.Function | None
    is_linear: bool
    compiled: bool = False
    library_path: str | None = None
    _compiled_cache: dict = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        kind = "compiled" if self.compiled else "SX"
        return (
            f"ModeFunctions({self.name!r}, mode={self.mode_dict}, {kind}, states={list(self.state_names)}, "
            f"inputs={list(self.input_names)}, outputs={list(self.output_names)}, "
            f"p={list(self.parameter_names)}, linear={self.is_linear})"
        )

    # --- sizes -------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states in this mode."""
        return len(self.state_names)

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return len(self.output_names)

    @property
    def n_parameters(self) -> int:
        """Number of symbolic parameters (length of ``p``; 0 when all are frozen)."""
        return len(self.parameter_names)

    @property
    def mode_dict(self) -> dict[str, str]:
        """The mode as a dict."""
        return dict(self.mode)

    def all_functions(self) -> dict[str, ca.Function]:
        """Role -> function, for the functions that exist."""
        out = {"dynamics": self.dynamics, "outputs": self.outputs}
        if self.jacobians is not None:
            out["jacobians"] = self.jacobians
        if self.state_space is not None:
            out["state_space"] = self.state_space
        return out

    # --- numeric helpers ----------------------------------------------------------------------
    def parameter_vector(self, p: Mapping[str, float] | Sequence[float] | None = None) -> np.ndarray:
        """``p`` as a vector in :attr:`parameter_names` order (from a mapping or a sequence).

        Raises
        ------
        ParameterError
            Naming the parameters without a value, or for a wrong length.
        """
        if p is None:
            p = {}
        if isinstance(p, Mapping):
            vals = check_parameter_values(p)
            missing = [n for n in self.parameter_names if n not in vals]
            if missing:
                raise ParameterError(
                    f"no value for the symbolic parameters {missing} of {self.name!r}; pass p={{name: value}} "
                    "or freeze them with parameters={...} when generating"
                )
            return np.array([vals[n] for n in self.parameter_names], dtype=float)
        arr = np.asarray(p, dtype=float).reshape(-1)
        if arr.size != self.n_parameters:
            raise ParameterError(
                f"p has {arr.size} entries, {self.name!r} has {self.n_parameters} symbolic parameters "
                f"{list(self.parameter_names)}"
            )
        return arr

    def _args(self, p) -> list:
        return [self.parameter_vector(p)] if self.n_parameters else []

    def _require_linear(self, what: str) -> None:
        if self.state_space is None:
            reason = "is not affine in x and u" if not self.is_linear else "was generated without it"
            raise NotLinearError(
                f"{what} of {self.name!r} in mode {self.mode_dict}: the model {reason}; use "
                "linearize(x0, u0) for a linearisation about an operating point"
            )

    def continuous(self, p=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Numeric continuous-time ``(A, B, C, D)`` (linear models).

        Raises
        ------
        NotLinearError
            For a nonlinear model or output map.
        """
        self._require_linear("continuous (A, B, C, D)")
        res = self.state_space.call(list(self._args(p)))  # a list even when p is empty
        return tuple(np.array(ca.DM(m).full(), dtype=float) for m in res)

    def discrete(self, dt: float, p=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Zero-order-hold ``(Ad, Bd, C, D)`` at sample time ``dt`` [s] (linear models)."""
        from .discretize import zoh

        return zoh(*self.continuous(p), dt)

    def linearize(self, x0, u0, p=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Numeric Jacobians ``(df/dx, df/du, dh/dx, dh/du)`` at ``(x0, u0)``."""
        if self.jacobians is None:
            raise NotLinearError(f"{self.name!r} was generated with jacobians=False; regenerate with jacobians=True")
        res = self.jacobians(np.asarray(x0, dtype=float), np.asarray(u0, dtype=float), *self._args(p))
        return tuple(np.array(ca.DM(m).full(), dtype=float) for m in res)

    def to_control(self, dt: float | None = None, p=None):
        """A python-control ``StateSpace`` with named signals (see :mod:`codegen.control_interop`)."""
        from .control_interop import to_statespace

        return to_statespace(self, dt=dt, p=p)

    # --- compiled path ------------------------------------------------------------------------
    def compile(self, cache_dir=None, compiler: str | None = None) -> ModeFunctions:
        """The same functions compiled to C and loaded from a cached shared library.

        Raises
        ------
        CompilerNotFoundError
            When the library is not cached yet and no C compiler is available.
        """
        if self.compiled:
            return self
        key = (str(cache_dir), compiler)
        if key not in self._compiled_cache:
            from .compiled import compile_functions

            roles = self.all_functions()
            lib = compile_functions(
                list(roles.values()), name=function_prefix(self.name, self.mode), cache_dir=cache_dir, compiler=compiler
            )
            self._compiled_cache[key] = self.with_functions(
                {role: lib[f.name()] for role, f in roles.items()}, library_path=str(lib.path)
            )
        return self._compiled_cache[key]

    def with_functions(self, functions: Mapping[str, ca.Function], library_path: str) -> ModeFunctions:
        """A compiled copy with the role -> function mapping replaced."""
        return replace(
            self,
            dynamics=functions["dynamics"],
            outputs=functions["outputs"],
            jacobians=functions.get("jacobians"),
            state_space=functions.get("state_space"),
            compiled=True,
            library_path=library_path,
            _compiled_cache={},
        )


def make_functions(
    model: Model,
    outputs: Mapping[str, OutputSpec] | Sequence[OutputSpec] | None = None,
    parameters: Mapping[sp.Symbol | str, float] | None = None,
    *,
    inputs: Sequence[sp.Symbol | str] | None = None,
    free_parameters: Sequence[sp.Symbol | str] | None = None,
    jacobians: bool = True,
    name: str | None = None,
) -> ModeFunctions:
    """Generate the CasADi functions of ``model``.

    Parameters
    ----------
    model
        A derived model (:meth:`bondgraph.BondGraph.derive`), any mode.
    outputs
        ``name -> spec`` or a sequence of specs (see :mod:`codegen.outputs`); default the states.
    parameters
        Values freezing parameters to numbers (by symbol or name).  The others stay symbolic
        and form the input ``p``.
    inputs
        The order of ``u`` (names or symbols); it may list signals the model does not use
        (e.g. a clutch torque in a mode where the clutch is locked), so that every mode of a
        switched graph takes the same ``u``.  Default: ``model.inputs``.
    free_parameters
        The order of ``p``; default the model's parameters without a value, sorted by name.
        When given, ``parameters`` may name parameters the model does not use.
    jacobians
        Also generate the Jacobian function.
    name
        Prefix of the function names (a C identifier); default from the model name and mode.

    Returns
    -------
    ModeFunctions

    Raises
    ------
    ParameterError, OutputSpecError, UnknownSymbolError, UnsupportedExpressionError
        Naming the parameter, output, symbol or sympy node concerned.
    """
    values = check_parameter_values(
        parameters, None if free_parameters is not None else model.parameters, f" of {model.name!r}"
    )
    specs = normalize_outputs(outputs)
    if specs is None:
        specs = {s.name: s for s in model.states}
    exprs = [resolve_output(model, n, s) for n, s in specs.items()]

    input_names = [getattr(s, "name", s) for s in (inputs if inputs is not None else model.inputs)]
    missing = [s.name for s in model.inputs if s.name not in input_names]
    if missing:
        raise UnknownSymbolError(
            f"inputs {missing} of {model.name!r} in mode {dict(model.mode)} are not in inputs={input_names}; "
            "add them (the model depends on them)"
        )
    if free_parameters is None:
        free_names = [s.name for s in model.parameters if s.name not in values]
    else:
        free_names = [getattr(s, "name", s) for s in free_parameters if getattr(s, "name", s) not in values]

    xs = [SX.sym(s.name) for s in model.states]
    us = [SX.sym(n) for n in input_names]
    ps = [SX.sym(n) for n in free_names]
    table: dict[str, SX | float] = dict(values)
    table.update({n: v for n, v in zip(free_names, ps, strict=True)})
    table.update({s.name: v for s, v in zip(model.states, xs, strict=True)})
    table.update({n: v for n, v in zip(input_names, us, strict=True)})

    prefix = name or function_prefix(model.name, model.mode)
    tr = SXTranslator(table, context=f"model {model.name!r} in mode {dict(model.mode)}")
    xdot = explicit_dynamics(tr.matrix(model.mass_matrix), tr.column(model.forcing))
    for i, d in enumerate(model.state_derivatives):  # outputs are in implicit form (they use x_dot)
        tr.bind(d, xdot[i])
    y = tr.column(exprs)

    x, u, p = _column(xs), _column(us), _column(ps)
    args = [x, u] + ([p] if ps else [])
    arg_names = ["x", "u"] + (["p"] if ps else [])
    dyn = ca.Function(f"{prefix}_dynamics", args, [xdot], arg_names, ["xdot"])
    out = ca.Function(f"{prefix}_outputs", args, [y], arg_names, ["y"])

    xu = ca.vertcat(x, u)
    jx, ju = ca.jacobian(xdot, x), ca.jacobian(xdot, u)
    hx, hu = ca.jacobian(y, x), ca.jacobian(y, u)
    linear = not any(ca.depends_on(j, xu) for j in (jx, ju, hx, hu) if j.numel() and xu.numel())
    jac = None
    if jacobians:
        jac = ca.Function(
            f"{prefix}_jacobians", args, [jx, ju, hx, hu], arg_names, ["df_dx", "df_du", "dy_dx", "dy_du"]
        )
    ss = None
    if linear:
        ss = ca.Function(
            f"{prefix}_state_space",
            [p] if ps else [],
            [ca.densify(m) for m in (jx, ju, hx, hu)],
            ["p"] if ps else [],
            ["A", "B", "C", "D"],
        )
    return ModeFunctions(
        name=model.name,
        mode=tuple(model.mode),
        state_names=tuple(s.name for s in model.states),
        input_names=tuple(input_names),
        output_names=tuple(specs),
        parameter_names=tuple(free_names),
        state_elements=tuple(model.state_elements),
        parameter_values=MappingProxyType(values),
        dynamics=dyn,
        outputs=out,
        jacobians=jac,
        state_space=ss,
        is_linear=linear,
    )
