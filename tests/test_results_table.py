"""Experiment 6's table logic (:mod:`bondshift.results`): the verdict and the equal-duration run.

The simulations are replaced by fakes whose speed phase is a known function of the duration asked
(so the secant steps and the verdict can be checked exactly); one real case checks that the table
asks the MIMO MPC again where the PID lands off the 0.4 s both were asked for.
"""

from __future__ import annotations

import pytest

from bondshift import results as R  # noqa: N812 (the module under test, short)
from shift_control.phases import ShiftType


def _m(T, jerk=1.0, heat=1000.0, asked=R.TARGET, **kw):
    out = {"completed": True, "asked_s": asked, "speed_phase_s": T, "target_s": asked, "peak_jerk_mps3": jerk,
           "clutch_energy_J": heat, "constraint_violations": 0, "solver_failures": 0, "phase_timeouts": 0,
           "landing_replans": 0}
    out.update(kw)
    return out


def _row(pid, mpc):
    row = {"pid": pid, "mimo_mpc": mpc, "duration_ratio": mpc["speed_phase_s"] / pid["speed_phase_s"],
           "jerk_ratio": mpc["peak_jerk_mps3"] / pid["peak_jerk_mps3"],
           "heat_ratio": mpc["clutch_energy_J"] / pid["clutch_energy_J"]}
    row["equal_duration"] = abs(row["duration_ratio"] - 1.0) <= R.EQUAL_DURATION
    return row


@pytest.mark.parametrize(("mpc", "met", "why"), [
    (_m(0.40, jerk=0.6, heat=700.0), True, ""),
    (_m(0.40, jerk=0.75, heat=700.0), False, "jerk 0.75 x"),
    (_m(0.40, jerk=0.6, heat=850.0), False, "heat 0.85 x"),
    (_m(0.46, jerk=0.6, heat=700.0), False, "speed phases differ 1.15 x"),
    (_m(0.40, jerk=0.1, heat=100.0, constraint_violations=3), False, "MIMO MPC violations (3)"),
    (_m(0.40, jerk=0.1, heat=100.0, completed=False), False, "MIMO MPC did not complete"),
    ({"error": "KickDownError: no flare"}, False, "MIMO MPC error: KickDownError"),
    (_m(0.40, jerk=0.6, heat=700.0, torque_response_s=1.2), False, "torque response 1.20 x"),
    (_m(0.40, jerk=0.6, heat=700.0, torque_response_s=1.1), True, ""),  # within EQUAL_RESPONSE
    (_m(0.40, jerk=0.6, heat=700.0, torque_response_s=0.7), True, ""),  # sooner is never a miss
])
def test_verdict_names_what_missed(mpc, met, why):
    pid = _m(0.40, torque_response_s=1.0) if "torque_response_s" in mpc else _m(0.40)
    row = _row(pid, mpc) if "error" not in mpc else {"pid": pid, "mimo_mpc": mpc}
    if "torque_response_s" in mpc:
        row["response_ratio"] = mpc["torque_response_s"] / pid["torque_response_s"]
        row["response_in_time"] = R._in_time(mpc, pid)
    got_met, got_why = R.verdict(row)
    assert got_met is met
    assert got_why.startswith(why)


def _fake_metrics(law):
    """A ``_metrics`` whose MIMO MPC lands at ``law(asked)`` [s]; records what it was asked."""
    asked = []

    def fake(controller, scenario, duration=R.TARGET, torque_use=None):
        assert controller == "mimo_mpc" and torque_use is None
        asked.append(duration)
        return _m(law(duration), jerk=0.5, heat=600.0, asked=duration)

    return fake, asked


def test_equal_duration_run_asks_for_the_pid_s_speed_phase(monkeypatch):
    fake, asked = _fake_metrics(lambda d: 0.9 * d + 0.04)  # lands 0.40 s when asked 0.40 s
    monkeypatch.setattr(R, "_metrics", fake)
    pid, mpc = _m(0.34), _m(0.40)
    again = R.equal_duration_run(None, pid, mpc)
    assert again is not None
    assert asked[0] == pytest.approx(0.40 * 0.34 / 0.40)
    assert abs(again["speed_phase_s"] / 0.34 - 1.0) <= R.EQUAL_DURATION
    assert again["asked_s"] == asked[-1]


def test_equal_duration_run_takes_secant_steps_until_within_tolerance(monkeypatch):
    fake, asked = _fake_metrics(lambda d: 0.2 + 0.5 * d)  # a weak response: one step is not enough
    monkeypatch.setattr(R, "_metrics", fake)
    pid, mpc = _m(0.30), _m(0.40)
    again = R.equal_duration_run(None, pid, mpc, attempts=4)
    assert again is not None and len(asked) >= 2
    assert abs(again["speed_phase_s"] / 0.30 - 1.0) <= R.EQUAL_DURATION


def _stretched(T0, u0=0.7, **extra):
    """A ``_metrics`` of a profile stretched to its torque: ``T0`` whatever is asked, ``T0 u0 / u`` with ``u``."""
    calls = []

    def fake(controller, scenario, duration=R.TARGET, torque_use=None):
        calls.append(torque_use)
        T = T0 if torque_use is None else T0 * u0 / torque_use
        out = _m(T, asked=duration, **extra)
        if torque_use is not None:
            out["torque_use"] = torque_use
        return out

    return fake, calls


def test_a_stretched_profile_is_asked_for_the_pid_s_duration_with_the_torque_that_needs(monkeypatch):
    fake, calls = _stretched(0.85)
    monkeypatch.setattr(R, "_metrics", fake)
    monkeypatch.setattr(R, "_torque_use", lambda scenario: 0.7)
    again = R.equal_duration_run(None, _m(0.69), _m(0.85))
    assert again is not None and again["speed_phase_s"] == pytest.approx(0.69)
    assert calls[-1] == pytest.approx(0.7 * 0.85 / 0.69) and again["asked_s"] == 0.69
    assert R._cell(again).endswith(f"EQ 0.69 u {0.7 * 0.85 / 0.69:.2f}")


@pytest.mark.parametrize(("pid_T", "law", "extra"), [
    (0.50, None, {}),  # stretched, and the PID's duration needs more than EQUAL_DURATION_TORQUE_USE
    (0.95, None, {}),  # stretched, but slower than the PID's: not slowed down
    (0.69, lambda d: 0.9 * d + 0.04, {"constraint_violations": 2}),  # the shorter run violates a constraint
])
def test_equal_duration_run_gives_up_without_a_clean_equal_run(monkeypatch, pid_T, law, extra):
    if law is None:
        fake, _ = _stretched(0.85, **extra)
    else:
        def fake(controller, scenario, duration=R.TARGET, torque_use=None):
            return _m(law(duration), asked=duration, **extra)
    monkeypatch.setattr(R, "_metrics", fake)
    monkeypatch.setattr(R, "_torque_use", lambda scenario: 0.7)
    assert R.equal_duration_run(None, _m(pid_T), _m(0.85)) is None


def test_case_row_keeps_the_first_run_and_compares_the_equal_one(monkeypatch):
    def fake(controller, scenario, duration=R.TARGET, torque_use=None):
        if controller == "pid":
            return _m(0.34, jerk=10.0, heat=3000.0)
        if controller == "ramp":
            return _m(0.38, jerk=20.0, heat=3500.0)
        return _m(duration * 0.97 + 0.002, jerk=2.0, heat=2000.0 * duration / 0.4, asked=duration)

    monkeypatch.setattr(R, "_metrics", fake)
    monkeypatch.setattr(R, "scenario_of", lambda *a, **k: None)
    row = R.case_row("1", "2", ShiftType.POUS, R.POINTS[ShiftType.POUS][1])
    assert row["mimo_mpc_at_target"]["asked_s"] == R.TARGET
    assert row["mimo_mpc"]["asked_s"] < R.TARGET
    assert row["equal_duration"] and row["met"]
    assert " EQ 0.3" in R._cell(row["mimo_mpc"])


def test_the_8hp_1_2_at_150_nm_is_compared_at_the_pid_s_duration():
    """The PID lands at 0.34 s of the 0.40 s asked; the MIMO MPC, asked again, within 10 % of it."""
    row = R.case_row("1", "2", ShiftType.POUS, R.POINTS[ShiftType.POUS][1], "zf-8hp70")
    assert row["pid"]["speed_phase_s"] < 0.36
    assert row["mimo_mpc_at_target"]["speed_phase_s"] > 1.1 * row["pid"]["speed_phase_s"]
    assert row["equal_duration"]
    assert row["mimo_mpc"]["asked_s"] < R.TARGET
    assert R._good(row["mimo_mpc"])


def test_the_seven_speed_2_1_coast_downshift_is_compared_at_the_pid_s_duration_with_more_torque():
    """At 2000 rpm the blip's profile needs 0.55 s at 70 % of the engine's torque, the PID drags in 0.49 s."""
    row = R.case_row("2", "1", ShiftType.PFDS, R.POINTS[ShiftType.PFDS][1])
    first, again = row["mimo_mpc_at_target"], row["mimo_mpc"]
    assert first["speed_phase_s"] > 1.1 * row["pid"]["speed_phase_s"]
    assert R._torque_use(R.scenario_of("2", "1", R.POINTS[ShiftType.PFDS][1])) < again["torque_use"]
    assert again["torque_use"] <= R.EQUAL_DURATION_TORQUE_USE
    assert row["equal_duration"] and R._good(again)


def _kickdown(lock=0.6, slope=0.75, **extra):
    """A ``_metrics`` of a kick-down whose torque response is ``lock + slope t_r``; records the reinstatements."""
    asked = []

    def fake(controller, scenario, duration=R.TARGET, torque_use=None, reinstatement=None):
        t_r = 0.45 if reinstatement is None else reinstatement
        asked.append(reinstatement)
        return _m(0.40, asked=duration, torque_response_s=lock + slope * t_r, reinstatement_s=t_r,
                  reinstatement_asked=reinstatement is not None, **extra)

    return fake, asked


def test_a_late_kick_down_is_asked_again_with_a_shorter_reinstatement(monkeypatch):
    fake, asked = _kickdown()
    monkeypatch.setattr(R, "_metrics", fake)
    mpc, pid = fake("mimo_mpc", None), _m(0.40, torque_response_s=0.8)
    asked.clear()
    again = R.equal_response_run(None, pid, mpc)
    assert again is not None and asked == [pytest.approx(0.45 - (0.9375 - 0.8))]  # one secant step of slope 1
    assert again["torque_response_s"] <= (1 + R.EQUAL_RESPONSE) * 0.8
    assert R._cell(again).endswith(f"R {asked[0]:.2f}") and not R._cell(mpc).endswith("R 0.45")


def test_the_reinstatement_s_secant_takes_a_weak_slope_into_account(monkeypatch):
    fake, asked = _kickdown(lock=0.5, slope=0.3)  # the response moves by 0.3 s per second of reinstatement
    monkeypatch.setattr(R, "_metrics", fake)
    mpc = fake("mimo_mpc", None)
    asked.clear()
    again = R.equal_response_run(None, _m(0.40, torque_response_s=0.55), mpc, attempts=3)
    assert again is not None and len(asked) >= 2 and asked[-1] < asked[0]


@pytest.mark.parametrize(("pid_response", "extra"), [
    (0.2, {}),  # even the shortest reinstatement is later than the PID's: no run is kept
    (0.8, {"constraint_violations": 1}),  # the prompt run violates a constraint
])
def test_equal_response_run_gives_up_without_a_clean_prompt_run(monkeypatch, pid_response, extra):
    fake, _ = _kickdown(**extra)
    monkeypatch.setattr(R, "_metrics", fake)
    mpc = _m(0.40, torque_response_s=0.9375, reinstatement_s=0.45)
    assert R.equal_response_run(None, _m(0.40, torque_response_s=pid_response), mpc, attempts=4) is None


def test_a_shift_without_a_torque_response_is_not_asked_again(monkeypatch):
    monkeypatch.setattr(R, "_metrics", lambda *a, **k: pytest.fail("no run expected"))
    assert R.equal_response_run(None, _m(0.40), _m(0.40)) is None  # not a kick-down: no response measured
    assert R.equal_response_run(None, _m(0.40, torque_response_s=1.0),
                                _m(0.40, torque_response_s=1.05, reinstatement_s=0.45)) is None  # in time


def test_the_5_4_kick_down_is_compared_at_the_pid_s_torque_response():
    """The kick-down path's 0.45 s reinstatement lands the new gear's torque 0.3 s after the PID's."""
    row = R.case_row("5", "4", ShiftType.PODS, R.POINTS[ShiftType.PODS][0])
    late, prompt = row["mimo_mpc_later_response"], row["mimo_mpc"]
    assert late["torque_response_s"] > 1.3 * row["pid"]["torque_response_s"] and late["reinstatement_s"] == 0.45
    assert prompt["reinstatement_asked"] and prompt["reinstatement_s"] < 0.3
    assert row["response_in_time"] and row["equal_duration"] and R._good(prompt)
    assert prompt["peak_jerk_mps3"] > late["peak_jerk_mps3"]  # the steeper rise costs jerk


def test_the_type_summary_counts_each_criterion_per_type():
    rows = [{"type": "POUS", "met": True, "duration_ratio": 1.0, "jerk_ratio": 0.5, "heat_ratio": 0.7},
            {"type": "POUS", "met": False, "duration_ratio": 1.2, "jerk_ratio": 0.9, "heat_ratio": 0.9},
            {"type": "PODS", "met": False, "duration_ratio": 1.0, "jerk_ratio": 0.6, "heat_ratio": 0.5,
             "response_ratio": 1.3}]
    text = R.type_summary(rows, markdown=True)
    assert "| POUS | 2 | 1 | 1 | - | 1 | 1 | 0.50-0.90 | 0.70-0.90 | 1.00-1.20 | - |" in text
    assert "| PODS | 1 | 0 | 1 | 0 | 1 | 1 | 0.60-0.60 | 0.50-0.50 | 1.00-1.00 | 1.30-1.30 |" in text
