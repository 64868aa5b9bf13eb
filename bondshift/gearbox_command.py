"""What ``bondshift derive`` and ``bondshift gears`` compute and print (the CLI only parses and echoes)."""

from __future__ import annotations

import json

from gearbox_models.gearbox import Gearbox
from gearbox_models.shift_elements import LOCKED

from .models import custom_report, gearbox_for, load_model, parse_mode

__all__ = ["derive_text", "gears_text", "locked_elements"]


def locked_elements(gearbox: Gearbox, items: list[str] | None) -> tuple[str, ...]:
    """The elements ``--mode`` locks, checked against the gearbox (slipping is the default)."""
    mode = parse_mode(items)
    unknown = sorted(set(mode) - set(gearbox.element_names))
    if unknown:
        raise ValueError(f"--mode names {unknown}, which are not shift elements of {gearbox.name}; its shift "
                         f"elements are {', '.join(gearbox.element_names)}")
    bad = {k: v for k, v in mode.items() if v not in (LOCKED, "slipping")}
    if bad:
        raise ValueError(f"--mode {bad}: a shift element is 'locked' or 'slipping'")
    return tuple(sorted(k for k, v in mode.items() if v == LOCKED))


def derive_text(model: str, mode: list[str] | None, *, latex: bool, as_json: bool) -> str:
    """The derivation report of ``model`` (a model, bond-graph file, gearbox or gearbox file) in ``mode``."""
    from gearbox_models.report import gearbox_report

    from .report import model_report

    gearbox = gearbox_for(model)
    if gearbox is not None:
        locked = locked_elements(gearbox, mode)
        report = custom_report(model)
        if report is not None and not locked:
            return report(latex=latex, as_json=as_json)
        return gearbox_report(gearbox, locked, latex=latex, as_json=as_json)
    return model_report(load_model(model), latex=latex, as_json=as_json, mode=parse_mode(mode) or None)


def gears_text(name: str, *, as_json: bool) -> str:
    """The synthesised shift table of gearbox ``name`` as text or JSON (keys ``gears``, ``combinations``, ...)."""
    from gearbox_models.gearboxes import load_gearbox
    from gearbox_models.synthesis import synthesise_table

    gearbox = load_gearbox(name)
    proposal = synthesise_table(gearbox)
    doc = proposal.as_dict()
    doc["given_table"] = _given_table(gearbox, proposal)
    if as_json:
        return json.dumps(doc, indent=2, allow_nan=False)
    lines = [f"{gearbox.name}: {doc['dof_all_open']} degrees of freedom with every element open; "
             f"{len(proposal.combinations)} combinations of {doc['dof_all_open'] - 1} elements derived",
             "  gear  engaged       ratio    step  alternatives"]
    steps = [*proposal.steps, None]
    for i, g in enumerate(proposal.gears):
        step = f"{steps[i]:6.3f}" if g.ratio > 0 and i < len(steps) and steps[i] is not None else "      "
        alt = ", ".join("+".join(a) for a in g.alternatives)
        lines.append(f"  {g.gear:>4}  {'+'.join(g.elements):12s} {g.ratio:7.3f}  {step}  {alt}")
    lines.append(f"     N  {'+'.join(proposal.neutral) or '(all open)'}")
    lines.append(f"spread {proposal.spread:.3f}; single-swap shifts: "
                 + ", ".join(f"{a}->{b} ({off} off, {on} on)" for a, b, off, on in proposal.single_swap_shifts))
    others = [c for c in proposal.combinations if c.kind != "gear"]
    if others:
        lines.append("not gears: " + "; ".join(f"{'+'.join(c.elements)} {c.kind}" for c in others))
    given = doc["given_table"]
    if given is not None:
        lines.append("the gearbox's own table " + ("is the proposal" if given["same_as_proposal"] else
                                                   f"differs from the proposal in gears {given['differs']}"))
    return "\n".join(lines)


def _given_table(gearbox: Gearbox, proposal) -> dict | None:
    if not gearbox.shift_table:
        return None
    proposed = proposal.table
    differs = [g for g, els in gearbox.shift_table if proposed.get(g) != els]
    return {"gears": {g: sorted(els) for g, els in gearbox.shift_table}, "same_as_proposal": not differs,
            "differs": differs}
