"""``modelDescription.xml`` of an FMI 2.0 FMU (Model Exchange and Co-Simulation).

Variables in value-reference order: states (``local``, ``continuous``, ``initial="exact"``),
their derivatives ``der(x)``, inputs, outputs (``output``, ``continuous``, calculated),
parameters (``parameter``, ``tunable``, ``exact``).  The ``ModelStructure`` lists outputs,
derivatives and initial unknowns with their structural dependencies on states and inputs.
"""

from __future__ import annotations

import datetime as _dt
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["BASE_UNITS", "FmuVariables", "model_description_xml"]

BASE_UNITS: Mapping[str, Mapping[str, int]] = {
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
}
"""Units the FMU may declare, with their SI base-unit exponents (others are left out)."""

_DERIVATIVE_UNIT = {"rad/s": "rad/s2", "m/s": "m/s2"}


@dataclass(frozen=True)
class FmuVariables:
    """Names, start values and units of an FMU's variables (see the module docstring)."""

    states: Sequence[str]
    inputs: Sequence[str]
    outputs: Sequence[str]
    parameters: Sequence[str]
    x_start: Sequence[float]
    u_start: Sequence[float]
    p_start: Sequence[float]
    units: Mapping[str, str]

    def unit(self, name: str) -> str | None:
        """The declared unit of ``name`` (only units of :data:`BASE_UNITS`)."""
        u = self.units.get(name)
        return u if u in BASE_UNITS else None

    def derivative_unit(self, state: str) -> str | None:
        """The unit of ``der(state)`` when the state's unit has a known time derivative."""
        return _DERIVATIVE_UNIT.get(self.units.get(state, ""))


def _fmt(v: float) -> str:
    return repr(float(v))


def _variable(parent: ET.Element, name: str, vr: int, attrs: dict[str, str], real: dict[str, str]) -> None:
    sv = ET.SubElement(parent, "ScalarVariable", {"name": name, "valueReference": str(vr), **attrs})
    ET.SubElement(sv, "Real", {k: v for k, v in real.items() if v is not None})


def _add_variables(root: ET.Element, v: FmuVariables) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    nx, nu, ny = len(v.states), len(v.inputs), len(v.outputs)
    for i, s in enumerate(v.states):
        _variable(mv, s, i, {"causality": "local", "variability": "continuous", "initial": "exact",
                             "description": "state"}, {"start": _fmt(v.x_start[i]), "unit": v.unit(s)})
    for i, s in enumerate(v.states):
        _variable(mv, f"der({s})", nx + i, {"causality": "local", "variability": "continuous",
                                             "description": f"time derivative of {s}"},
                  {"derivative": str(i + 1), "unit": v.derivative_unit(s)})
    for i, s in enumerate(v.inputs):
        _variable(mv, s, 2 * nx + i, {"causality": "input", "variability": "continuous"},
                  {"start": _fmt(v.u_start[i]), "unit": v.unit(s)})
    for i, s in enumerate(v.outputs):
        _variable(mv, s, 2 * nx + nu + i, {"causality": "output", "variability": "continuous"},
                  {"unit": v.unit(s)})
    for i, s in enumerate(v.parameters):
        _variable(mv, s, 2 * nx + nu + ny + i, {"causality": "parameter", "variability": "tunable",
                                                "initial": "exact"},
                  {"start": _fmt(v.p_start[i]), "unit": v.unit(s)})


def _dependencies(row: np.ndarray, nx: int) -> str:
    """1-based ModelVariables indices of the states and inputs a row of the sparsity depends on."""
    out = []
    for col in np.flatnonzero(row):
        out.append(col + 1 if col < nx else 2 * nx + (col - nx) + 1)
    return " ".join(str(i) for i in out)


def _add_structure(root: ET.Element, v: FmuVariables, sparsity: np.ndarray) -> None:
    nx, nu = len(v.states), len(v.inputs)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    y_index = [2 * nx + nu + i + 1 for i in range(len(v.outputs))]
    dx_index = [nx + i + 1 for i in range(nx)]
    for i, idx in enumerate(y_index):
        ET.SubElement(outputs, "Unknown", {"index": str(idx), "dependencies": _dependencies(sparsity[nx + i], nx)})
    if nx:
        ders = ET.SubElement(ms, "Derivatives")
        for i, idx in enumerate(dx_index):
            ET.SubElement(ders, "Unknown", {"index": str(idx), "dependencies": _dependencies(sparsity[i], nx)})
    unknowns = sorted([(idx, sparsity[i]) for i, idx in enumerate(dx_index)]
                      + [(idx, sparsity[nx + i]) for i, idx in enumerate(y_index)], key=lambda t: t[0])
    if unknowns:
        init = ET.SubElement(ms, "InitialUnknowns")
        for idx, _row in unknowns:  # no dependencies attribute: they may also depend on parameters
            ET.SubElement(init, "Unknown", {"index": str(idx)})


def _add_units(root: ET.Element, v: FmuVariables) -> None:
    names = {v.unit(n) for n in [*v.states, *v.inputs, *v.outputs, *v.parameters]}
    names |= {v.derivative_unit(s) for s in v.states}
    names.discard(None)
    if not names:
        return
    defs = ET.SubElement(root, "UnitDefinitions")
    for name in sorted(names):
        unit = ET.SubElement(defs, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[name].items()})


def model_description_xml(
    *,
    model_name: str,
    identifier: str,
    guid: str,
    description: str,
    variables: FmuVariables,
    sparsity: np.ndarray,
    source_files: Sequence[str],
    stop_time: float = 1.0,
    generator: str = "bondshift",
) -> str:
    """The XML text (UTF-8 declaration included).

    Parameters
    ----------
    model_name, identifier, guid, description
        ``modelName``, ``modelIdentifier`` (also the binary's stem), ``guid``, ``description``.
    variables
        The variables (:class:`FmuVariables`).
    sparsity
        Boolean ``(nx + ny, nx + nu)``: which states and inputs each derivative and output depends on.
    source_files
        File names under ``sources/`` (listed as ``SourceFiles``).
    stop_time
        ``DefaultExperiment`` stop time [s].
    generator
        ``generationTool``.
    """
    now = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model_name, "guid": guid, "description": description,
        "generationTool": generator, "generationDateAndTime": now, "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0",
    })
    caps = {"modelIdentifier": identifier, "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "true"}
    for kind, extra in (("ModelExchange", {}), ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true"})):
        el = ET.SubElement(root, kind, {**caps, **extra})
        files = ET.SubElement(el, "SourceFiles")
        for f in source_files:
            ET.SubElement(files, "File", {"name": f})
    _add_units(root, variables)
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": _fmt(stop_time)})
    _add_variables(root, variables)
    _add_structure(root, variables, sparsity)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
