"""The MIMO MPC's handover from torque to speed phase: continuous in the offgoing clutch's remaining torque.

The phase machine ends the torque phase in the first sample whose offgoing torque is below its
threshold, so a tiny change of the plant can move the end by a whole sample.  The planned path
(:class:`shift_control.trajectory.OutputTorquePath`) starts the speed phase at the drive level
the gearbox carries, the offgoing clutch's share included (:meth:`~OutputTorquePath.handover_drive`),
and at the interpolated threshold crossing plus one sample (:meth:`~OutputTorquePath.speed_phase_origin`),
so that the shift varies smoothly with the plant (issues #13, #14).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bondshift.experiments import NOMINAL, evaluate, plan_for
from shift_control.trajectory import OutputTorquePath, StaticInversion

PLAN = plan_for(NOMINAL)
DT = 0.01
THRESHOLD = 7.0  # [N m], about the phase machine's 5 % of the 3 -> 4's planned offgoing torque


def _path() -> OutputTorquePath:
    return OutputTorquePath(PLAN, max_engine_torque=350.0, inversion=StaticInversion(PLAN))


def _origin(offgoing: list[float], t0: float = 0.2) -> float:
    """The speed phase's origin when the torque phase saw ``offgoing[:-1]`` and the speed phase starts on the last."""
    path = _path()
    path.start_torque_phase(t0, DT, THRESHOLD)
    for k, e in enumerate(offgoing[:-1]):
        path.torque_phase(t0 + k * DT, 0.0, 100.0, 20.0, e)
    return path.speed_phase_origin(t0 + (len(offgoing) - 1) * DT, offgoing[-1])


def test_handover_drive_is_the_static_output_torque_with_the_offgoing_share():
    """With both clutches holding, D0 = T_out / i_new for every split between the two clutches."""
    path, inv = _path(), StaticInversion(PLAN)
    out = 1.3 * PLAN.to_ratio * abs(PLAN.input_torque)
    for T1 in (50.0, 150.0, 230.0):
        engine = inv.torque_phase_engine(out, T1)
        offgoing = path.k_off * (engine - T1 / path.k_on)  # the module docstring's T_off
        assert path.handover_drive(T1, offgoing) == pytest.approx(out / PLAN.to_ratio, rel=1e-12)
    assert path.handover_drive(200.0, 0.0) == pytest.approx(200.0 / path.k_on)


def test_speed_phase_origin_is_continuous_across_the_sample_the_threshold_falls_in():
    """The end moving by a sample moves the origin by as little as the crossing moves (<= 1 % of a sample here)."""
    eps = 1e-3
    # the sample at 0.23 s just below the threshold: the speed phase starts there
    early = _origin([120.0, 60.0, 20.0, THRESHOLD - eps])
    # just above: one more torque-phase sample, the speed phase starts at 0.24 s
    late = _origin([120.0, 60.0, 20.0, THRESHOLD + eps, 3.0])
    assert early == pytest.approx(0.23 + DT, abs=1e-4)
    assert late == pytest.approx(early, abs=0.01 * DT)
    # never before the phase machine's start, at most a sample after it; its own time on a timeout
    assert 0.23 < _origin([120.0, 60.0, 20.0, 1.0]) <= 0.23 + DT
    assert _origin([120.0, 60.0, 20.0, 10.0]) == pytest.approx(0.23)


def test_peak_jerk_varies_smoothly_with_the_friction_over_the_torque_phase_end():
    """3 -> 4 POUS, 2500 rpm / 250 N m, MIMO MPC, friction 0.985 ... 1.015 in steps of 0.5 %.

    Before the change the jerk jumped by up to 1.15 m/s^3 between neighbouring steps (38 % of
    the nominal 2.99 m/s^3) where the torque phase's end moved by a sample, and its spread over
    the scan was 1.16 m/s^3.  The torque phase still ends in different samples over the scan
    (checked), but a 0.5 % friction step now moves the peak jerk by less than 12 % of the
    nominal (measured 0.16 m/s^3 = 8 % at most, the other steps 1-4 %), and the spread stays below
    20 % (measured 0.27 m/s^3 = 14 %): a third of a one-sample jump or less.
    """
    scales = np.round(np.arange(0.985, 1.0151, 0.005), 3)
    jerk, ends = [], set()
    for f in scales:
        m = evaluate("mimo_mpc", replace(NOMINAL, friction_scale=float(f)))
        jerk.append(m["peak_jerk_mps3"])
        ends.add(round(next(r.end for r in m["_controller"].log.records if r.phase.value == "TORQUE"), 3))
        assert m["completed"] and m["constraint_violations"] == 0
    nominal = jerk[list(scales).index(1.0)]
    assert len(ends) >= 2, f"the scan must move the torque phase's end over a sample; ends {ends}"
    steps = np.abs(np.diff(jerk))
    assert steps.max() < 0.12 * nominal, f"peak jerk {np.round(jerk, 3)} m/s^3"
    assert max(jerk) - min(jerk) < 0.2 * nominal, f"peak jerk {np.round(jerk, 3)} m/s^3"

