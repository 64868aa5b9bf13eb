"""What is exported: one derived mode of a bond graph, its CasADi functions, names and units.

:func:`export_target` takes any bond graph and mode; :func:`gearbox_target` a
:class:`~gearbox_models.gearbox.Gearbox` and its locked elements (then the units are known:
speeds in rad/s, torques in N m, inertias in kg m^2).  Both derive the mode, check that every
symbolic parameter has a (start) value and generate the functions with the parameters left
symbolic, so that an FMU can expose them as tunable parameters.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import sympy as sp

from bondgraph import BondGraph, BondGraphError, Model
from codegen import ModeFunctions, make_functions
from codegen.functions import check_parameter_values

from .errors import ModeNotDerivableError, UnboundParameterError
from .naming import c_identifier

__all__ = ["ExportTarget", "default_outputs", "export_target", "gearbox_target"]


@dataclass(frozen=True, eq=False)
class ExportTarget:
    """One derived mode ready to export.

    Attributes
    ----------
    name
        The model's name (e.g. ``"seven-speed"``).
    identifier
        A C identifier naming it (prefix of the generated C functions).
    mode
        Switched element -> mode.
    model
        The derived :class:`bondgraph.Model`.
    functions
        Its CasADi functions (SX), parameters left symbolic in :attr:`ModeFunctions.parameter_names` order.
    parameter_starts
        Start value of every symbolic parameter.
    units
        Variable name (state, input, output, parameter) -> unit string (FMI syntax, e.g.
        ``"rad/s"``, ``"N.m"``); names without a known unit are absent.
    description
        One line for the artefacts' headers.
    """

    name: str
    identifier: str
    mode: Mapping[str, str]
    model: Model
    functions: ModeFunctions
    parameter_starts: Mapping[str, float]
    units: Mapping[str, str] = field(default_factory=dict)
    description: str = ""

    @property
    def parameter_vector(self) -> list[float]:
        """The start values in :attr:`ModeFunctions.parameter_names` order."""
        return [self.parameter_starts[n] for n in self.functions.parameter_names]

    def unit(self, name: str) -> str | None:
        """The unit of variable ``name``, or ``None`` when it is not known."""
        return self.units.get(name)


def default_outputs(graph: BondGraph, mode: Mapping[str, str] | None = None) -> list[str]:
    """The flow of every inertia (``f(I)``), the effort of every compliance (``e(C)``) and the
    effort of every switched element that ``mode`` puts in a flow-imposing form (a locked clutch's
    reaction torque)."""
    out = []
    for name, el in graph.elements.items():
        if el.kind == "I":
            out.append(f"f({name})")
        elif el.kind == "C":
            out.append(f"e({name})")
    for name, m in (mode or {}).items():
        if m == "locked":
            out.append(f"e({name})")
    return out


def _derive(graph: BondGraph, mode: Mapping[str, str] | None) -> Model:
    try:
        return graph.derive(dict(mode) if mode else None)
    except (BondGraphError, ZeroDivisionError) as exc:
        raise ModeNotDerivableError(
            f"mode {dict(mode or {})} of {graph.name!r} does not derive: {exc}; choose another --mode"
        ) from exc


def _parameter_starts(model: Model, parameters: Mapping[str, float] | None, hint: str) -> dict[str, float]:
    values = check_parameter_values(parameters, model.parameters, f" of {model.name!r}")
    missing = sorted(s.name for s in model.parameters if s.name not in values)
    if missing:
        raise UnboundParameterError(
            f"{model.name!r} has symbolic parameters without a value: {missing}; give each one a (start) value "
            f"with --param NAME=VALUE{hint}"
        )
    return values


def export_target(
    graph: BondGraph,
    mode: Mapping[str, str] | None = None,
    parameters: Mapping[str | sp.Symbol, float] | None = None,
    outputs: Sequence[str] | None = None,
    *,
    units: Mapping[str, str] | None = None,
    identifier: str | None = None,
    hint: str = "",
) -> ExportTarget:
    """Derive ``graph`` in ``mode`` and generate what an export needs.

    Parameters
    ----------
    graph
        Any bond graph (with or without switched elements).
    mode
        Switched element -> mode name (others take their default).
    parameters
        Start value of every symbolic parameter (they stay parameters of the artefact).
    outputs
        Output specs (:mod:`codegen.outputs`); default :func:`default_outputs`.
    units
        Known units by variable name.
    identifier
        C identifier of the model; default the sanitised graph name.
    hint
        Appended to the unbound-parameter message (e.g. how to get a numeric model).

    Raises
    ------
    ModeNotDerivableError
        When the mode is not a mode of the graph or does not derive.
    UnboundParameterError
        Naming the parameters without a value.
    InvalidIdentifierError
        When the identifier is not a C identifier after sanitising.
    codegen.errors.OutputSpecError, codegen.errors.ParameterError
        For a bad output spec or parameter value.
    """
    ident = c_identifier(identifier or graph.name, "model identifier")
    model = _derive(graph, mode)
    starts = _parameter_starts(model, parameters, hint)
    specs = list(outputs) if outputs else default_outputs(graph, dict(model.mode))
    free = sorted(s.name for s in model.parameters)
    try:
        fns = make_functions(model, specs, {}, free_parameters=free, jacobians=False, name=ident)
    except (BondGraphError, KeyError) as exc:
        raise ModeNotDerivableError(f"outputs {specs} of {graph.name!r}: {exc}") from exc
    where = ", ".join(f"{k}={v}" for k, v in model.mode) or "no switched elements"
    return ExportTarget(
        name=graph.name,
        identifier=ident,
        mode=MappingProxyType(dict(model.mode)),
        model=model,
        functions=fns,
        parameter_starts=MappingProxyType({n: starts[n] for n in free}),
        units=MappingProxyType(dict(units or {})),
        description=f"{graph.name} ({where}), exported by bondshift",
    )


_ROTATION = {"f": "rad/s", "e": "N.m"}


def gearbox_units(model: Model, output_names: Sequence[str]) -> dict[str, str]:
    """Units of a gearbox mode: member speeds rad/s, torques N m, inertias kg m^2, ratios 1."""
    units = {s.name: "rad/s" for s in model.states}
    units.update({s.name: "N.m" for s in model.inputs if s.name.startswith("tau")})
    for name in output_names:
        if name[:2] in ("f(", "e(", "f[", "e["):
            units[name] = _ROTATION[name[0]]
    for s in model.parameters:
        units[s.name] = "kg.m2" if s.name.startswith("I_") else "1"
    return units


def gearbox_target(
    gearbox,
    locked: Sequence[str] = (),
    parameters: Mapping[str, float] | None = None,
    outputs: Sequence[str] | None = None,
    *,
    symbolic: bool = False,
    identifier: str | None = None,
) -> ExportTarget:
    """The mode of ``gearbox`` locking ``locked`` (every other element slips), with units.

    Parameters
    ----------
    gearbox
        A :class:`~gearbox_models.gearbox.Gearbox`.
    locked
        The engaged (locked) shift elements, e.g. ``["Cl2"]`` for the 7-speed's 3 -> 4 speed phase.
    parameters
        Values of ratios and inertias the gearbox leaves symbolic (or overrides with ``symbolic``).
    symbolic
        Keep every ratio and inertia symbolic: they become parameters of the artefact with the
        gearbox's numbers as start values.
    outputs, identifier
        As in :func:`export_target`; default outputs are every member speed and the reaction
        torque of every locked element.

    Raises
    ------
    ModeNotDerivableError, UnboundParameterError, InvalidIdentifierError
        As :func:`export_target`; ``GearboxError`` (a ValueError) for an unknown element.
    """
    mode = gearbox.mode(locked)
    graph = gearbox.bond_graph(symbolic=symbolic)
    starts = {str(k): float(v) for k, v in gearbox.substitutions().items()} if symbolic else {}
    starts.update(parameters or {})
    probe = _derive(graph, mode)
    used = {s.name for s in probe.parameters}
    starts = {k: v for k, v in starts.items() if k in used or k in (parameters or {})}
    specs = list(outputs) if outputs else default_outputs(graph, mode)
    return export_target(
        graph, mode, starts, specs, units=gearbox_units(probe, specs), identifier=identifier,
        hint=" or give the gearbox numbers for every ratio and inertia",
    )
