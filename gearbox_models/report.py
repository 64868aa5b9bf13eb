"""The derivation report of a gearbox: A, B, U, causality and the gear table.

For any :class:`~gearbox_models.gearbox.Gearbox`: the mode asked for (default every element
slipping) is derived with the ratios and inertias as symbols, giving ``A dx/dt = B tau`` and
the slip-speed map ``U`` (rows: :func:`~gearbox_models.modes.slip_speed_names`); the gear
table is derived with the gearbox's numbers.  The thesis' 7-speed adds its ratio
expressions and the ratios quoted by the thesis.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping

import sympy as sp

from .gearbox import Gearbox
from .modes import analyse_mode, slip_speed_names, slip_speed_outputs
from .parameters import DEFAULT_GEARBOX, GearboxParameters
from .quoted import QUOTED_RATIOS
from .shift_table import analyse_gear

__all__ = ["gearbox_report", "gearbox_summary", "seven_speed_report", "seven_speed_summary", "thesis_comparison"]


def _model_and_slip_map(gearbox: Gearbox, locked: Iterable[str]):
    """The mode's symbolic model and its slip-speed map ``U``."""
    symbolic = gearbox.symbolic()
    model = symbolic.derive(symbolic.mode(locked))
    return model, sp.Matrix(slip_speed_outputs(model, symbolic)).jacobian(model.states)


def _gear_rows(gearbox: Gearbox, sub: Mapping, expressions: bool, quoted: Mapping[str, float]) -> list[dict]:
    rows = []
    for g, engaged in gearbox.table.items():
        a = analyse_gear(g, gearbox)
        ratio = float(sp.sympify(a.ratio).xreplace(sub))
        q = quoted.get(g)
        row = {
            "gear": g,
            "locked": sorted(engaged),
            "ratio": ratio,
            "reflected_inertia_kgm2": float(sp.sympify(a.reflected_inertia).xreplace(sub)),
            "static_torque_per_input": {k: float(sp.sympify(v).xreplace(sub)) for k, v in a.static_torques.items()},
        }
        if expressions:
            row["ratio_expression"] = sp.sstr(a.ratio)
        if quoted:
            row["quoted_ratio"] = q
            row["residual_pct"] = None if q is None else 100 * (ratio / q - 1)
        rows.append(row)
    return rows


def gearbox_summary(gearbox: Gearbox, locked: Iterable[str] = (), *, _derived=None,
                    quoted: Mapping[str, float] | None = None, symbolic_gears: bool = False) -> dict:
    """Everything the report shows, JSON-ready (expressions as text).

    The gear rows are derived from ``gearbox`` as given, or (``symbolic_gears``, and always
    when it lacks numbers) from its symbolic form with its numbers substituted, which adds
    the ratio expressions.
    """
    locked = tuple(sorted(locked))
    model, U = _derived or _model_and_slip_map(gearbox, locked)
    sub = gearbox.substitutions()
    symbolic = symbolic_gears or not gearbox.is_numeric
    return {
        "gearbox": gearbox.name,
        "model": model.name,
        "locked": list(locked),
        "kind": analyse_mode(locked, gearbox).kind if locked else "all slipping",
        "states": [str(x) for x in model.states],
        "inputs": [str(u) for u in model.inputs],
        "causality": dict(model.causal_graph.storage_causality.items()),
        "A": _rows(model.mass_matrix),
        "B": _rows(model.input_matrix),
        "U": _rows(U),
        "U_rows": list(slip_speed_names(gearbox)),
        "parameters": {str(k): float(v) for k, v in sub.items() if sp.sympify(v).is_number},
        "gears": _gear_rows(gearbox.symbolic() if symbolic else gearbox, sub, symbolic, quoted or {}),
    }


def seven_speed_summary(params: GearboxParameters = DEFAULT_GEARBOX, _derived=None) -> dict:
    """The thesis' gearbox: ratio expressions from the symbolic gearbox, numbers from ``params``, quoted ratios."""
    from .seven_speed import seven_speed_gearbox

    return gearbox_summary(seven_speed_gearbox(params), _derived=_derived, quoted=QUOTED_RATIOS, symbolic_gears=True)


def _rows(m: sp.Matrix) -> list[list[str]]:
    return [[sp.sstr(e) for e in row] for row in m.tolist()]


def gearbox_report(gearbox: Gearbox, locked: Iterable[str] = (), *, latex: bool = False, as_json: bool = False,
                   summary: dict | None = None, _derived=None) -> str:
    """The report as plain text, LaTeX (matrices) or JSON (``summary``/``_derived``: already computed)."""
    derived = _derived or _model_and_slip_map(gearbox, locked)
    s = summary or gearbox_summary(gearbox, locked, _derived=derived)
    if as_json:
        return json.dumps(s, indent=2)
    model, U = derived
    where = "every shift element slipping" if not s["locked"] else f"{'+'.join(s['locked'])} locked ({s['kind']})"
    lines = [f"gearbox {s['gearbox']}, {where}: A dx/dt = B tau, x = {s['states']}", f"tau = {s['inputs']}",
             "causality of the inertias:"]
    lines += [f"  {n:16s} {c}" for n, c in s["causality"].items()]
    if latex:
        lines += [f"A = {sp.latex(model.mass_matrix)}", f"B = {sp.latex(model.input_matrix)}", f"U = {sp.latex(U)}"]
    else:
        for name in ("A", "B", "U"):
            lines.append(f"{name} =")
            lines += ["  [" + ", ".join(r) + "]" for r in s[name]]
        lines.append(f"  (rows of U: {', '.join(s['U_rows'])})")
    lines += _gear_table(s)
    return "\n".join(lines)


def _gear_table(s: dict) -> list[str]:
    rows = s["gears"]
    quoted = any("quoted_ratio" in r for r in rows)
    lines = ["gear ratios" + (" (derived vs quoted)" if quoted else " (derived)") + ":",
             "  gear  engaged        derived  reflected inertia [kg m^2]" + ("  quoted  residual" if quoted else "")]
    for g in rows:
        line = f"  {g['gear']:>4}  {'+'.join(g['locked']):13s}  {g['ratio']:7.3f}  {g['reflected_inertia_kgm2']:10.4f}"
        if quoted:
            q = "" if g["quoted_ratio"] is None else f"{g['quoted_ratio']:6.2f}"
            res = "" if g["residual_pct"] is None else f"{g['residual_pct']:+7.2f} %"
            line += f"                  {q:>6}  {res}"
        lines.append(line)
        if "ratio_expression" in g:
            lines.append(f"        ratio = {g['ratio_expression']}")
    return lines


def seven_speed_report(*, latex: bool = False, as_json: bool = False,
                       params: GearboxParameters = DEFAULT_GEARBOX) -> str:
    """The thesis' gearbox report (with the quoted ratios and the ratio expressions)."""
    from .seven_speed import seven_speed_gearbox

    gb = seven_speed_gearbox(params)
    derived = _model_and_slip_map(gb, ())
    summary = seven_speed_summary(params, derived)
    summary["thesis_comparison"] = comparison = thesis_comparison(*derived)
    text = gearbox_report(gb, latex=latex, as_json=as_json, summary=summary, _derived=derived)
    if as_json:
        return text
    text += "\n  (6th and R cannot meet the quoted values together with the others: the kinematics force them)"
    return text + "\n" + "\n".join(_thesis_lines(comparison))


def _entry_differences(expected: sp.MatrixBase, got: sp.MatrixBase, by_name: Mapping[str, sp.Symbol]) -> list:
    """``None`` where ``sympy.simplify(expected - got) == 0``, else that difference as text; row by row."""
    ref = expected.xreplace({s: by_name.get(s.name, s) for s in expected.free_symbols})
    rows = []
    for i in range(ref.rows):
        diffs = [sp.simplify(ref[i, j] - got[i, j]) for j in range(ref.cols)]
        rows.append([None if d == 0 else sp.sstr(d) for d in diffs])
    return rows


def thesis_comparison(model, U: sp.MatrixBase) -> dict:
    """The derived A, B, U of the 7-speed (every element slipping) against the thesis' published matrices.

    Parameters
    ----------
    model
        The derived model of the mode with every shift element slipping (states, inputs, mass
        and input matrices).
    U
        Its speed map (rows :data:`~gearbox_models.thesis_reference.THESIS_U_ROWS`).

    Returns
    -------
    dict
        ``source``; ``row_names`` (matrix -> the names of its rows); ``order_matches`` (states and
        inputs in the thesis' order: only then are the entries compared); ``matrices``: name -> rows
        of entries, ``None`` where equal, else the difference *thesis - derived* as text; ``equal``:
        every entry equal.  The thesis' side is :mod:`gearbox_models.thesis_reference` with its
        symbols matched to the model's by name.
    """
    from . import thesis_reference as ref

    order = (tuple(map(str, model.states)) == ref.THESIS_STATES and tuple(map(str, model.inputs)) == ref.THESIS_INPUTS
             and U.shape == ref.THESIS_U.shape)
    states = list(ref.THESIS_STATES)  # row i of A and B: the equation of state i
    out = {"source": ref.SOURCE, "order_matches": order, "row_names": {"A": states, "B": states,
           "U": list(ref.THESIS_U_ROWS)}, "matrices": {}, "equal": False}
    if not order:
        return out
    got = {"A": model.mass_matrix, "B": model.input_matrix, "U": U}
    expected = {"A": ref.THESIS_A, "B": ref.THESIS_B, "U": ref.THESIS_U}
    by_name = {s.name: s for m in got.values() for s in m.free_symbols}
    out["matrices"] = {k: _entry_differences(expected[k], got[k], by_name) for k in expected}
    out["equal"] = all(d is None for rows in out["matrices"].values() for row in rows for d in row)
    return out


def _thesis_lines(comparison: dict) -> list[str]:
    """The comparison section of the report: one line per matrix row, ``equal`` or the difference per entry."""
    lines = [f"comparison with the thesis' matrices ({comparison['source']}), entry by entry, thesis - derived:"]
    if not comparison["order_matches"]:
        return [*lines, "  the states or inputs are not in the thesis' order: the entries are not compared"]
    for name, rows in comparison["matrices"].items():
        n = sum(len(r) for r in rows)
        same = sum(d is None for r in rows for d in r)
        lines.append(f"  {name}: " + (f"all {n} entries equal" if same == n else f"{n - same} of {n} entries differ"))
        lines += [f"    {label:6s} [" + ", ".join("equal" if d is None else d for d in r) + "]"
                  for label, r in zip(comparison["row_names"][name], rows, strict=True)]
    lines.append("  A, B and U equal the thesis'" if comparison["equal"] else "  the derived matrices differ from the "
                 "thesis' where shown")
    return lines
