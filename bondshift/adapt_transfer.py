"""Experiment 5c: the first shift of a cell after other cells have learnt its packs (issue 14, the first shift).

A TCU meets most cells for the first time in a car whose other shifts it has already learnt.  Each
case here runs a **teacher** (a few shifts of one shift at one operating point, adaptation on)
and then the first shift of a **student** cell twice: from the nominal values (a fresh state:
what experiment 5's first shift measures) and from the teacher's state, where the student's new
cell starts from what the learnt cells know of its shift, its packs and its engine
(:mod:`shift_control.cell_prior`).  The student's own learning curve (its cell alone, five
shifts) is the reference the prior is measured against.

``PYTHONPATH=. python -m bondshift.adapt --transfer --markdown`` prints the table.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .adapt import REAL_SENSOR_NOISE_RPM, run_sequence, shift_scenario

__all__ = ["TRANSFER_CASES", "TRANSFER_VARIATIONS", "TransferCase", "run_transfer", "transfer_experiment",
           "transfer_summary"]


@dataclass(frozen=True)
class TransferCase:
    """A teacher and a student shift (``"FROM-TO"``, a type, optional ``torque`` [N m] and ``speed`` [rpm])."""

    name: str
    teacher: tuple[str, str, Mapping[str, float]]
    student: tuple[str, str, Mapping[str, float]]
    gearbox: str = ""

    def scenarios(self):
        """The teacher's and the student's :class:`~bondshift.scenarios.ShiftScenario`."""
        return tuple(shift_scenario(s, kind, gearbox=self.gearbox, **dict(point))
                     for s, kind, point in (self.teacher, self.student))


TRANSFER_CASES: Sequence[TransferCase] = (
    TransferCase("3-4 at 175 N m after 3-4 at 250 N m (same shift)", ("3-4", "POUS", {}),
                 ("3-4", "POUS", {"torque": 175.0, "speed": 2200.0})),
    TransferCase("3-4 POUS after 4-3 PODS (Cl1 acts in both)", ("4-3", "PODS", {}), ("3-4", "POUS", {})),
    TransferCase("5-6 POUS after 2-3 POUS (Cl3 oncoming in both)", ("2-3", "POUS", {}), ("5-6", "POUS", {})),
    TransferCase("8HP 7-8 POUS after 5-6 POUS (E oncoming in both)", ("5-6", "POUS", {}), ("7-8", "POUS", {}),
                 gearbox="zf-8hp70"),
)
"""The cases: the same shift at another point, a clutch acting in a downshift and then an upshift, a pack oncoming in
two upshifts of the seven-speed and of the 8HP."""

TRANSFER_VARIATIONS: Mapping[str, Mapping[str, float]] = {
    "friction -20 %": {"friction": 0.8},
    "friction +20 %": {"friction": 1.2},
    "pack spread +-20 %": {"friction_spread": 0.2, "seed": 3},
    "friction -20 %, T_e +20 %": {"friction": 0.8, "torque_estimate": 1.2},
}
"""The plant variations of the table (experiment 5's first-shift misses), each with the sensor noise."""


def run_transfer(case: TransferCase, kind: str, variations: Mapping[str, float], *, teacher_shifts: int = 4,
                 own_shifts: int = 5) -> dict:
    """One case: the teacher's sequence, the student's first shift fresh and from the teacher's state, its own curve.

    Returns
    -------
    dict
        ``nominal`` (the student's nominal metrics), ``fresh`` and ``prior`` (its first shift's row of
        :func:`~bondshift.adapt.run_sequence`), ``own`` (its rows learning alone), ``teacher`` (the teacher's
        rows) and ``wall_time_s``.
    """
    t0 = time.perf_counter()
    teacher, student = case.scenarios()
    taught = run_sequence(kind, variations, teacher_shifts, scenario=teacher)
    own = run_sequence(kind, variations, own_shifts, scenario=student)
    prior = run_sequence(kind, variations, 1, scenario=student, state=taught["state"], nominal=own["nominal"])
    return {"case": case.name, "controller": kind, "nominal": own["nominal"], "fresh": own["shifts"][0],
            "prior": prior["shifts"][0], "own": own["shifts"], "teacher": taught["shifts"],
            "wall_time_s": time.perf_counter() - t0}


def transfer_experiment(cases: Sequence[TransferCase] = TRANSFER_CASES,
                        variations: Mapping[str, Mapping[str, float]] = TRANSFER_VARIATIONS,
                        controllers: Sequence[str] = ("mimo_mpc", "pid"), noise: float = REAL_SENSOR_NOISE_RPM,
                        progress=None) -> list[dict]:
    """Every case x variation x controller (:func:`run_transfer`), with sensor noise; the rows."""
    rows = []
    for case in cases:
        for name, var in variations.items():
            v = {**var, "speed_noise": noise} if noise else dict(var)
            for kind in controllers:
                r = run_transfer(case, kind, v)
                r["variation"] = name
                rows.append(r)
                if progress:
                    progress(f"{case.name}, {name}, {kind}: {r['wall_time_s']:.1f} s")
    return rows


def _sources(row: Mapping) -> str:
    by: dict[str, list[str]] = {}
    for quantity, source in row["start"]["from"].items():
        by.setdefault(source.split("@")[0], []).append(quantity)
    return "; ".join(f"{'+'.join(sorted(q))} of {s}" for s, q in by.items()) or "nothing"


def transfer_summary(rows: Sequence[Mapping], *, markdown: bool = False) -> str:
    """The table: the student's first shift over its nominal, fresh and from the learnt cells, and its own 5th."""
    head = ["case", "variation", "controller", "nominal jerk", "1st fresh/nom", "1st from learnt/nom",
            "own 5th/nom", "E 1st fresh/nom", "E 1st learnt/nom", "viol (learnt)", "1st <= 2 x nom", "taken"]
    body = []
    for r in rows:
        nom = r["nominal"]
        fresh, prior, own = r["fresh"], r["prior"], r["own"][-1]
        j = [x["peak_jerk_mps3"] / nom["peak_jerk_mps3"] for x in (fresh, prior, own)]
        e = [x["clutch_energy_J"] / nom["clutch_energy_J"] for x in (fresh, prior)]
        ok = j[1] <= 2.0 and prior["completed"] and prior["constraint_violations"] == 0
        body.append([r["case"], r["variation"], r["controller"], f"{nom['peak_jerk_mps3']:.2f}", f"{j[0]:.2f}",
                     f"{j[1]:.2f}", f"{j[2]:.2f}", f"{e[0]:.2f}", f"{e[1]:.2f}", str(prior["constraint_violations"]),
                     "met" if ok else "missed", _sources(prior)])
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|",
                          *("| " + " | ".join(b) + " |" for b in body)])
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    return "\n".join(["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)),
                      *("  ".join(c.ljust(w) for c, w in zip(b, widths, strict=True)) for b in body)])
