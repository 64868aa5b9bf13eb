"""A library of generated functions per mode of a (switched) bond graph.

:class:`ModelLibrary` derives a mode on first request, generates its CasADi functions and
keeps them, so the simulator and the MPC ask once per mode and never see sympy::

    lib = ModelLibrary(graph, outputs={"tau_Cl2": "e(Cl2)", "w_slip_Cl1": "f(Cl1)"},
                       parameters=values)
    fns = lib.functions({"Cl2": "locked", "Cl1": "slipping"}, compiled=True)
    xdot = fns.dynamics(x, u)

Every mode takes the same input vector ``u`` (all signals of the graph, in declaration
order; a mode ignores the signals it does not use), the same parameter vector ``p`` (the
parameters without a value), and returns the same outputs ``y``.  The states differ
between modes (a locked clutch removes one); :attr:`ModeFunctions.state_elements` tells
which storage element each state belongs to.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType

import sympy as sp

from bondgraph import AlgebraicLoopError, BondGraph, CausalityError

from .functions import ModeFunctions, check_parameter_values, make_functions
from .outputs import OutputSpec, normalize_outputs

__all__ = ["ModelLibrary"]

Mode = tuple[tuple[str, str], ...]


class ModelLibrary:
    """Generated functions of every mode of ``graph``, made on demand and cached.

    Parameters
    ----------
    graph
        The bond graph (with or without :class:`~bondgraph.Switched` elements).
    outputs
        Output specs shared by all modes (see :mod:`codegen.outputs`); default the states
        of each mode.
    parameters
        Values freezing parameters (by name or symbol); the rest stay symbolic (input ``p``).
    states, simplify
        Passed to :meth:`bondgraph.BondGraph.derive`.
    compiled
        Default of :meth:`functions`: return compiled (C) functions.
    cache_dir, compiler
        For the compiled path (see :mod:`codegen.compiled`).
    jacobians
        Also generate the Jacobian functions.

    Raises
    ------
    ParameterError
        For values naming unknown parameters or not being numbers.
    """

    def __init__(
        self,
        graph: BondGraph,
        outputs: Mapping[str, OutputSpec] | Sequence[OutputSpec] | None = None,
        parameters: Mapping[sp.Symbol | str, float] | None = None,
        *,
        states: str = "flow",
        simplify: bool | None = None,
        compiled: bool = False,
        cache_dir: str | os.PathLike | None = None,
        compiler: str | None = None,
        jacobians: bool = True,
    ):
        self.graph = graph
        self.outputs = normalize_outputs(outputs)
        self.states = states
        self.simplify = simplify
        self.compiled = compiled
        self.cache_dir = cache_dir
        self.compiler = compiler
        self.jacobians = jacobians
        signals: dict[sp.Symbol, None] = {}
        params: set[sp.Symbol] = set()
        for el in graph.elements.values():
            signals.update(dict.fromkeys(el.signal_symbols()))
            params |= el.parameter_symbols()
        self.input_symbols: tuple[sp.Symbol, ...] = tuple(signals)
        self.parameters: tuple[sp.Symbol, ...] = tuple(sorted(params - set(signals), key=lambda s: s.name))
        values = check_parameter_values(parameters, self.parameters, f" of {graph.name!r}")
        self.parameter_values: Mapping[str, float] = MappingProxyType(values)
        self.parameter_names: tuple[str, ...] = tuple(s.name for s in self.parameters if s.name not in values)
        self._sx: dict[Mode, ModeFunctions] = {}
        self._compiled: dict[Mode, ModeFunctions] = {}

    # --- modes -------------------------------------------------------------------------------
    @property
    def input_names(self) -> tuple[str, ...]:
        """The common input vector ``u`` (graph signals in declaration order)."""
        return tuple(s.name for s in self.input_symbols)

    def mode(self, mode: Mapping[str, str] | Iterable[tuple[str, str]] | None = None) -> Mode:
        """Normalise a (partial) mode (missing elements take their default)."""
        return self.graph.mode(mode)

    def modes(self) -> list[Mode]:
        """Every combination of the switched elements' modes (``[()]`` for a plain graph)."""
        switched = self.graph.switched
        combos = itertools.product(*(sorted(s.modes) for s in switched))
        return [self.graph.mode(dict(zip((s.name for s in switched), c, strict=True))) for c in combos]

    # --- functions ---------------------------------------------------------------------------
    def functions(
        self, mode: Mapping[str, str] | Iterable[tuple[str, str]] | None = None, *, compiled: bool | None = None
    ) -> ModeFunctions:
        """The functions of ``mode`` (derived, generated and, if asked, compiled on first use).

        Parameters
        ----------
        mode
            Switched element -> mode name; elements not named take their default mode.
        compiled
            Compiled C functions instead of SX ones (default: the library's ``compiled``).

        Raises
        ------
        ModeError, CausalityError, DerivationError
            From :mod:`bondgraph`, when the mode is invalid or cannot be derived.
        CompilerNotFoundError
            For ``compiled=True`` without a C compiler (and no cached library).
        """
        key = self.mode(mode)
        compiled = self.compiled if compiled is None else compiled
        if key not in self._sx:
            self._sx[key] = self._generate(key)
        if not compiled:
            return self._sx[key]
        if key not in self._compiled:
            self._compiled[key] = self._sx[key].compile(self.cache_dir, self.compiler)
        return self._compiled[key]

    def __getitem__(self, mode) -> ModeFunctions:
        return self.functions(mode)

    def _generate(self, mode: Mode) -> ModeFunctions:
        model = self.graph.derive(dict(mode), states=self.states, simplify=self.simplify)
        extra = [s for s in model.inputs if s not in set(self.input_symbols)]  # input derivatives
        return make_functions(
            model,
            self.outputs,
            self.parameter_values,
            inputs=[*self.input_symbols, *extra],
            free_parameters=self.parameter_names,
            jacobians=self.jacobians,
        )

    def precompile(
        self,
        modes: Iterable[Mapping[str, str] | Mode] | None = None,
        *,
        skip: tuple[type, ...] = (CausalityError, AlgebraicLoopError),
    ) -> dict[Mode, ModeFunctions]:
        """Generate ``modes`` (default: all) and compile them into one shared library (one compiler run).

        Modes whose derivation raises one of ``skip`` are left out: by default causal
        conflicts and singular algebraic loops (e.g. more locked shift elements than the
        gearbox has degrees of freedom, where the reaction torques are not unique).
        Returns mode -> compiled functions.
        """
        from .compiled import compile_functions
        from .functions import function_prefix

        wanted = [self.mode(m) for m in (self.modes() if modes is None else modes)]
        sx: dict[Mode, ModeFunctions] = {}
        for m in wanted:
            try:
                sx[m] = self.functions(m, compiled=False)
            except skip:
                continue
        todo = [m for m in sx if m not in self._compiled]
        if todo:
            fns = [f for m in todo for f in sx[m].all_functions().values()]
            lib = compile_functions(
                fns, name=function_prefix(self.graph.name, ()) + f"_{len(todo)}modes",
                cache_dir=self.cache_dir, compiler=self.compiler,
            )
            for m in todo:
                roles = sx[m].all_functions()
                self._compiled[m] = sx[m].with_functions(
                    {r: lib[f.name()] for r, f in roles.items()}, library_path=str(lib.path)
                )
        return {m: self._compiled[m] for m in sx}

    def __repr__(self) -> str:
        return (
            f"ModelLibrary({self.graph.name!r}, {len(self.modes())} modes, {len(self._sx)} generated, "
            f"inputs={list(self.input_names)}, outputs={list(self.outputs or ['<states>'])})"
        )
