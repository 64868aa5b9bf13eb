"""Experiment 6 as one picture: the MIMO MPC's peak jerk and clutch heat over the PID's, one point per case.

Each row of :func:`bondshift.results.results` that has the two ratios is a point at
:math:`(J_{MIMO}/J_{PID},\\ E_{MIMO}/E_{PID})`, its colour the shift type, its marker the gearbox,
filled where the row meets the target and hollow where it does not; the target region
(:math:`J \\le 0.70\\,J_{PID}`, :math:`E \\le 0.80\\,E_{PID}`, ``bondshift.results.JERK_TARGET`` and
``HEAT_TARGET``) is shaded.  A point in the region but hollow missed on
something else (the speed phases more than 10 % apart, a violation); its row in the table says which.
Both axes are logarithmic: a ratio of 0.5 is as far below 1 as 2 is above it.

``python -m bondshift.results --figure FILE`` draws it after the run; ``--rows FILE`` draws (and
tabulates) the rows a previous ``--json FILE`` wrote, without simulating.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from .files import atomic_output
from .results import HEAT_TARGET, JERK_TARGET

__all__ = ["TYPE_COLOURS", "ratio_figure", "ratio_points"]

TYPE_COLOURS = {"POUS": "C0", "PODS": "C3", "PFUS": "C2", "PFDS": "C1"}
"""The colour of each shift type's points."""

_MARKERS = ("o", "s", "^", "D")


def ratio_points(tables: Mapping[str, Sequence[Mapping]]) -> list[dict]:
    """The rows that have both ratios, as ``gearbox``, ``type``, ``shift``, ``point``, ``jerk``, ``heat``, ``met``.

    Rows without a comparison (a controller's error, the PID incomplete) have no ratios and are left out.
    """
    out = []
    for table, rows in tables.items():
        for r in rows:
            if "jerk_ratio" in r and "heat_ratio" in r:
                out.append({"gearbox": r.get("gearbox", table), "type": r["type"], "shift": r["shift"],
                            "point": r["point"], "jerk": float(r["jerk_ratio"]), "heat": float(r["heat_ratio"]),
                            "met": bool(r["met"])})
    return out


def ratio_figure(tables: Mapping[str, Sequence[Mapping]], path: str | Path) -> Path:
    """Draw the ratios of every case of ``tables`` (name -> rows of :func:`bondshift.results.case_row`) into ``path``.

    Returns the path written (the format by its suffix, as matplotlib reads it; written atomically).

    Raises
    ------
    ValueError
        When no row of ``tables`` has the two ratios (nothing to draw).
    """
    from matplotlib.figure import Figure

    points = ratio_points(tables)
    if not points:
        raise ValueError("no row with a MIMO/PID jerk and heat ratio to draw; run the table first "
                         "(python -m bondshift.results --json FILE)")
    fig = Figure(figsize=(8.5, 6))
    ax = fig.subplots()
    ax.set_xscale("log")
    ax.set_yscale("log")
    lo = min(0.5 * min(p["jerk"] for p in points), 0.5 * min(p["heat"] for p in points), 0.3)
    hi = max(1.5 * max(p["jerk"] for p in points), 1.5 * max(p["heat"] for p in points), 1.5)
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.fill_between([lo, JERK_TARGET], lo, HEAT_TARGET, color="0.88", zorder=0, label="target region")
    ax.axvline(1.0, color="0.6", lw=0.8)
    ax.axhline(1.0, color="0.6", lw=0.8)
    gearboxes = list(dict.fromkeys(p["gearbox"] for p in points))
    markers = {name: _MARKERS[i % len(_MARKERS)] for i, name in enumerate(gearboxes)}
    for gearbox in gearboxes:
        for kind, colour in TYPE_COLOURS.items():
            for met in (True, False):
                sel = [p for p in points if p["gearbox"] == gearbox and p["type"] == kind and p["met"] is met]
                if not sel:
                    continue
                ax.scatter([p["jerk"] for p in sel], [p["heat"] for p in sel], marker=markers[gearbox], s=36,
                           facecolors=colour if met else "none", edgecolors=colour, linewidths=1.2,
                           label=f"{gearbox} {kind} {'met' if met else 'missed'} ({len(sel)})")
    met = sum(p["met"] for p in points)
    ax.set_xlabel("peak jerk, MIMO MPC / PID [-]")
    ax.set_ylabel("clutch heat, MIMO MPC / PID [-]")
    ax.set_title(f"Experiment 6: every case, target met in {met} of {len(points)} (filled); "
                 f"target <= {JERK_TARGET:.2f} x jerk and <= {HEAT_TARGET:.2f} x heat (shaded)", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    path = Path(path)
    with atomic_output(path) as tmp:  # a temporary file, renamed into place when complete
        fig.savefig(tmp, dpi=110)  # the format by the suffix (png without one)
    return path
