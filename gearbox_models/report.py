"""The derivation report of the 7-speed gearbox: A, B, U, causality and the ratio table."""

from __future__ import annotations

import json

import sympy as sp

from .modes import default_gearbox, slip_speed_names, slip_speed_outputs
from .parameters import DEFAULT_GEARBOX, GearboxParameters
from .quoted import QUOTED_RATIOS
from .shift_table import GEARS, SHIFT_TABLE, analyse_gear

__all__ = ["seven_speed_report", "seven_speed_summary"]


def _model_and_slip_map():
    """The all-slipping model and its slip-speed map ``U`` (rows: :func:`slip_speed_names`)."""
    model = default_gearbox().derive()
    return model, sp.Matrix(slip_speed_outputs(model)).jacobian(model.states)


def seven_speed_summary(params: GearboxParameters = DEFAULT_GEARBOX, _derived=None) -> dict:
    """Everything the report shows, JSON-ready (expressions as text)."""
    model, U = _derived or _model_and_slip_map()
    sub = params.substitutions()
    gears = []
    for g in GEARS:
        a = analyse_gear(g)
        ratio = float(a.ratio.subs(sub))
        quoted = QUOTED_RATIOS.get(g)
        gears.append({
            "gear": g,
            "locked": sorted(SHIFT_TABLE[g]),
            "ratio_expression": sp.sstr(a.ratio),
            "ratio": ratio,
            "quoted_ratio": quoted,
            "residual_pct": None if quoted is None else 100 * (ratio / quoted - 1),
            "reflected_inertia_kgm2": float(a.reflected_inertia.subs(sub)),
            "static_torque_per_input": {k: float(v.subs(sub)) for k, v in a.static_torques.items()},
        })
    return {
        "model": model.name,
        "states": [str(x) for x in model.states],
        "inputs": [str(u) for u in model.inputs],
        "causality": {n: c for n, c in model.causal_graph.storage_causality.items()},
        "A": _rows(model.mass_matrix),
        "B": _rows(model.input_matrix),
        "U": _rows(U),
        "U_rows": list(slip_speed_names()),
        "parameters": {str(k): v for k, v in sub.items()},
        "gears": gears,
    }


def _rows(m: sp.Matrix) -> list[list[str]]:
    return [[sp.sstr(e) for e in row] for row in m.tolist()]


def seven_speed_report(*, latex: bool = False, as_json: bool = False,
                       params: GearboxParameters = DEFAULT_GEARBOX) -> str:
    """The report as plain text, LaTeX (matrices) or JSON."""
    model, U = derived = _model_and_slip_map()
    s = seven_speed_summary(params, derived)
    if as_json:
        return json.dumps(s, indent=2)
    lines = [f"7-speed gearbox (thesis), all six shift elements slipping: A dx/dt = B tau, x = {s['states']}"]
    lines.append(f"tau = {s['inputs']}")
    lines.append("causality of the inertias:")
    lines += [f"  {n:16s} {c}" for n, c in s["causality"].items()]
    if latex:
        lines += [f"A = {sp.latex(model.mass_matrix)}", f"B = {sp.latex(model.input_matrix)}", f"U = {sp.latex(U)}"]
    else:
        for name, rows in (("A", s["A"]), ("B", s["B"]), ("U", s["U"])):
            lines.append(f"{name} =")
            lines += ["  [" + ", ".join(r) + "]" for r in rows]
        lines.append(f"  (rows of U: {', '.join(s['U_rows'])})")
    h = params
    lines.append(f"gear ratios at h1 = {h.h1}, h2 = {h.h2}, h3 = {h.h3} (derived vs quoted in the thesis):")
    lines.append("  gear  locked       ratio expression                         derived  quoted  residual")
    for g in s["gears"]:
        res = "" if g["residual_pct"] is None else f"{g['residual_pct']:+7.2f} %"
        quoted = "" if g["quoted_ratio"] is None else f"{g['quoted_ratio']:6.2f}"
        lines.append(
            f"  {g['gear']:>4}  {'+'.join(g['locked']):11s}  {g['ratio_expression']:40s} "
            f"{g['ratio']:7.3f}  {quoted:>6}  {res}"
        )
    lines.append("  (6th and R cannot meet the quoted values together with the others: the kinematics force them)")
    return "\n".join(lines)
