"""The MIMO MPC in power-off shifts (issue 13): the PFDS landing on the synchronisation band.

:mod:`shift_control.landing` plans the profile so that the speed phase ends (its slip enters the
phase machine's band) at the feasible duration, slowly, instead of at about 0.82 of it with the
blip still raised; the closed-loop check runs the 6 -> 5 PFDS at 2000 rpm, the row whose peak jerk
was at that lock (about 6 s for the two runs).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.profiles import SpeedProfile, front_loaded, minimum_jerk
from shift_control.errors import ShiftControlError
from shift_control.landing import band_crossing, band_landing
from shift_control.strategy import PhaseSettings

BAND = PhaseSettings().slip_band


def _quintic(s0: float = 34.0, landing: float = 0.5, duration: float = 0.4, t0: float = 0.25) -> SpeedProfile:
    return SpeedProfile(s0, -landing, duration, t0)


def test_the_quintic_enters_the_band_before_its_end():
    p = _quintic()
    tau = band_crossing(p, BAND)
    assert float(minimum_jerk(tau)) == pytest.approx((34.0 - BAND) / 34.5, abs=1e-12)
    assert float(p.value(p.t_start + tau * p.duration)) == pytest.approx(BAND, abs=1e-9)
    assert 0.78 < tau < 0.86  # the MIMO MPC's early landing: 0.82-0.89 x the PID's speed phase


@pytest.mark.parametrize("exponent", [2.0, 4.0, 7.95])
def test_a_band_landing_enters_the_band_at_the_duration_more_slowly(exponent):
    p = _quintic()
    landed = band_landing(p, BAND, p.duration, exponent)
    assert (landed.w_start, landed.w_end, landed.t_start, landed.exponent) == (p.w_start, p.w_end, p.t_start,
                                                                                exponent)
    t_band = p.t_start + p.duration
    assert float(landed.value(t_band)) == pytest.approx(BAND, abs=1e-9)
    assert landed.duration > p.duration
    # the rate at the band: the shape's, over the stretched duration, below the quintic's at its crossing
    tau_q = band_crossing(p, BAND)
    rate_quintic = abs(float(p.derivative(p.t_start + tau_q * p.duration)))
    rate = abs(float(landed.derivative(t_band)))
    tau_p = p.duration / landed.duration
    assert rate == pytest.approx(34.5 * float(front_loaded(tau_p, exponent, 1)) / landed.duration, rel=1e-9)
    assert rate < rate_quintic


@pytest.mark.parametrize("profile, band, duration, exponent, message", [
    (_quintic(), BAND, 0.4, 1.5, r"landing exponent must be >= 2 .*found 1\.5; None keeps the quintic"),
    (_quintic(), BAND, 0.0, 4.0, r"landing duration must be positive, found 0\.0"),
    (_quintic(), math.nan, 0.4, 4.0, r"slip band must be a finite number, found nan"),
    (_quintic(s0=0.8), BAND, 0.4, 4.0, r"from above the slip band 1\.05 rad/s to below it; found 0\.8 -> -0\.5"),
])
def test_a_bad_landing_is_a_typed_error_naming_the_value(profile, band, duration, exponent, message):
    with pytest.raises(ShiftControlError, match=message):
        band_landing(profile, band, duration, exponent)


def _run(scenario, landing: bool):
    from bondshift.experiments import make_controller
    from bondshift.scenarios import run_shift
    from simulator.metrics import jerk

    ctl = make_controller("mimo_mpc", scenario, 0.4)
    if not landing:
        ctl.law.landing_exponent = None  # the same law and tuning with the quintic to -s_l
    run = run_shift(scenario, ctl, "mimo_mpc")
    res = run.results
    tj, j = jerk(res.time, res["a_vehicle"], cutoff_hz=10.0)
    speed = next(p for p in res.phases if p.name == "SPEED")
    after = (tj > speed.end) & (tj <= max(p.end for p in res.phases))
    return run.metrics, ctl.law, float(np.max(np.abs(j[after])))


def test_the_mimo_mpc_lands_a_pfds_at_the_planned_duration_without_the_lock_jerk():
    from bondshift.results import POINTS, scenario_of
    from shift_control.phases import ShiftType

    sc = scenario_of("6", "5", POINTS[ShiftType.PFDS][1])
    landed, law, lock_landed = _run(sc, landing=True)
    quintic, law_q, lock_quintic = _run(sc, landing=False)
    for m in (landed, quintic):
        assert m["completed"] and m["constraint_violations"] == 0
    planned = law.speed_phase_duration
    assert law.pid.profile.duration > planned  # stretched past the phase's end
    assert landed["speed_phase_s"] == pytest.approx(planned, rel=0.10)
    assert law_q.speed_phase_duration is None and law_q.pid.profile.duration == pytest.approx(planned)
    assert quintic["speed_phase_s"] < 0.9 * planned  # the early landing it replaces
    assert lock_landed < 0.6 * lock_quintic  # the jerk after the speed phase (the lock)


def test_the_landing_is_for_power_off_downshifts_only():
    from plans import case_plan

    from shift_control.phases import ShiftType
    from shift_control.speed_laws import MPCSpeedLaw

    plan = case_plan("4", "5", ShiftType.PFUS)
    with pytest.raises(ShiftControlError, match=r"landing_exponent is for power-off downshifts \(PFDS\); the PFUS "
                                                r"4->5 runs with landing_exponent=None"):
        MPCSpeedLaw(plan, 0.4, mimo=True, landing_exponent=4.0)
