"""simulator.metrics on synthetic signals with known answers."""

import math
import re

import numpy as np
import pytest
from scipy import signal as sps

from simulator.metrics import (
    MetricsError,
    ShiftMetrics,
    clutch_energy,
    clutch_power,
    completion,
    compute_metrics,
    constraint_violations,
    friction_energy,
    jerk,
    jerk_sampling_error,
    non_finite_metrics,
    oncoming_lock_failure,
    output_torque_dip,
    output_torque_loss,
    phase_duration,
    shift_time,
    shift_window,
    torque_response,
    vdv,
    wd_frequency_response,
    wd_sos,
)
from simulator.results import Phase, Results, UnknownSignalError

UPSHIFT = (Phase("PREP", 1.0, 1.2), Phase("TORQUE", 1.2, 1.5), Phase("SPEED", 1.5, 2.0), Phase("REINST", 2.0, 2.2))

# ISO 2631-1:1997 Table 3, Wd nominal weighting factors (x 1000)
ISO_WD_TABLE = {0.5: 853, 1.0: 1011, 2.0: 890, 4.0: 512, 8.0: 253, 16.0: 125, 31.5: 63.2, 63.0: 29.5}


# --- ISO 2631-1 Wd ------------------------------------------------------------------------


@pytest.mark.parametrize(("f", "nominal"), ISO_WD_TABLE.items())
def test_wd_continuous_matches_iso_table(f, nominal):
    assert abs(wd_frequency_response(f)) == pytest.approx(nominal / 1000, rel=0.01)


@pytest.mark.parametrize("fs", [1000.0, 2000.0])
def test_wd_discrete_matches_iso_table(fs):
    f = np.array([1.0, 8.0, 16.0])
    _, h = sps.sosfreqz(wd_sos(fs), worN=f, fs=fs)
    np.testing.assert_allclose(np.abs(h), [1.011, 0.253, 0.125], rtol=0.02)
    # pre-warped corners: the digital filter follows the analogue one closely below 30 Hz
    f = np.array([0.5, 2.0, 4.0, 31.5])
    _, h = sps.sosfreqz(wd_sos(fs), worN=f, fs=fs)
    np.testing.assert_allclose(np.abs(h), np.abs(wd_frequency_response(f)), rtol=0.005)


def test_wd_low_sample_rate_drops_band_limit():
    assert wd_sos(100.0).shape == (2, 6)
    assert wd_sos(1000.0).shape == (3, 6)


# --- jerk -----------------------------------------------------------------------------------


def test_jerk_of_sine_is_analytic():
    A, f, fc, fs = 2.0, 1.0, 10.0, 1000.0
    t = np.arange(0, 10.0 + 0.5 / fs, 1 / fs)
    tj, j = jerk(t, A * np.sin(2 * np.pi * f * t), cutoff_hz=fc)
    gain = 1 / (1 + (f / fc) ** 4)  # zero-phase 2nd-order Butterworth: |H|^2
    mid = (tj > 2) & (tj < 8)
    expected = A * 2 * np.pi * f * gain
    assert np.max(np.abs(j[mid])) == pytest.approx(expected, rel=1e-3)
    np.testing.assert_allclose(j[mid], expected * np.cos(2 * np.pi * f * tj[mid]), atol=2e-3 * expected)


def test_jerk_resamples_non_uniform_time_with_events():
    t = np.concatenate([np.linspace(0, 1, 501), np.linspace(1, 2, 1001)])  # repeated 1.0, two step sizes
    a = 0.5 * t
    tj, j = jerk(t, a, sample_rate_hz=1000.0)
    assert tj[1] - tj[0] == pytest.approx(1e-3)
    np.testing.assert_allclose(j[100:-100], 0.5, rtol=1e-6)


def test_jerk_cutoff_above_nyquist_is_an_error():
    t = np.arange(0, 1, 0.01)
    with pytest.raises(MetricsError, match=r"cut-off 60 Hz must be below the Nyquist frequency 50 Hz of the sample "
                       r"time 0.01 s \(100 Hz sample rate\); use a sample time below 0.00833333 s"):
        jerk(t, np.zeros_like(t), cutoff_hz=60.0)


def test_jerk_nyquist_figure_is_half_the_sample_rate():
    """dt 50 ms: 20 Hz sampling, Nyquist 10 Hz (the message said 'Nyquist at 20 Hz')."""
    t = np.arange(0, 1, 0.05)
    with pytest.raises(MetricsError, match=r"Nyquist frequency 10 Hz of the sample time 0.05 s \(20 Hz sample rate\)"):
        jerk(t, np.zeros_like(t), cutoff_hz=10.0)
    assert jerk_sampling_error(0.05) == jerk_sampling_error(0.05, 10.0) is not None
    assert jerk_sampling_error(0.049) is None


@pytest.mark.parametrize(
    ("dt", "cutoff", "match"),
    [
        (0.0, 10.0, r"sample time must be a positive finite number \[s\], found 0.0"),
        (-0.01, 10.0, r"positive finite number \[s\], found -0.01"),
        (math.inf, 10.0, r"found inf"),
        (math.nan, 10.0, r"found nan"),
        (0.01, 0.0, r"jerk cut-off must be a positive finite frequency \[Hz\], found 0.0"),
        (0.1, 10.0, r"cut-off 10 Hz must be below the Nyquist frequency 5 Hz.*below 0.05 s"),
    ],
)
def test_jerk_sampling_error_table(dt, cutoff, match):
    problem = jerk_sampling_error(dt, cutoff)
    assert problem is not None and re.search(match, problem), problem


# --- VDV ------------------------------------------------------------------------------------


def test_vdv_of_sine_is_analytic():
    A, f, fs, T = 1.5, 1.0, 1000.0, 60.0
    t = np.arange(0, 10.0 + T + 0.5 / fs, 1 / fs)
    a = A * np.sin(2 * np.pi * f * t)
    w = abs(wd_frequency_response(f))
    expected = w * A * (3 * T / 8) ** 0.25  # ∫ sin^4 over whole periods = 3T/8
    window = (10.0, 10.0 + T)  # skip the weighting filter's start-up transient
    assert vdv(t, a, window=window) == pytest.approx(expected, rel=2e-3)
    assert vdv(t, a, window=window, k=1.4) == pytest.approx(1.4 * expected, rel=2e-3)


def test_vdv_of_a_steady_acceleration_is_zero_from_a_steady_start():
    """Wd has no DC gain: a car accelerating steadily feels nothing, unless the filter starts at rest."""
    t = np.arange(0.0, 3.0, 1e-3)
    a = np.full_like(t, 2.2)
    assert vdv(t, a) == pytest.approx(0.0, abs=1e-9)
    assert vdv(t, a, steady_start=False) > 0.5  # the 0.4 Hz high-pass's start-up transient
    step = np.where(t < 1.0, 2.2, 1.2)  # the same 1 m/s^2 step from rest or from 2.2 m/s^2
    assert vdv(t, step) == pytest.approx(vdv(t, step - 2.2), rel=1e-9)


# --- phases, torque dip -----------------------------------------------------------------------


def test_phase_durations_and_shift_time():
    assert phase_duration(UPSHIFT, "TORQUE") == pytest.approx(0.3)
    assert phase_duration(UPSHIFT, "SPEED") == pytest.approx(0.5)
    assert shift_time(UPSHIFT) == pytest.approx(0.8)  # 1.2 (torque phase starts) .. 2.0 (synchronised)
    assert shift_window(UPSHIFT) == (1.2, 2.0)
    downshift = (Phase("PREP", 0.0, 0.1), Phase("SPEED", 0.1, 0.4), Phase("TORQUE", 0.4, 0.55))
    assert shift_time(downshift) == pytest.approx(0.45)
    assert math.isnan(phase_duration(downshift, "REINST"))
    assert math.isnan(shift_time([Phase("PREP", 0.0, 1.0)]))
    twice = (Phase("TORQUE", 0.0, 0.1), Phase("TORQUE", 0.5, 0.7))
    assert phase_duration(twice, "TORQUE") == pytest.approx(0.3)


def test_output_torque_dip_of_synthetic_dip():
    t = np.linspace(0.0, 3.0, 3001)
    tau = np.full_like(t, 300.0)
    dip = (t > 1.2) & (t < 2.0)
    tau[dip] = 300.0 - 90.0 * np.sin(np.pi * (t[dip] - 1.2) / 0.8)  # down to 210 N m at 1.6 s
    assert output_torque_dip(t, tau, 1.2, 2.2) == pytest.approx(30.0, rel=1e-5)
    assert output_torque_dip(t, -tau, 1.2, 2.2) == pytest.approx(30.0, rel=1e-5)  # coast: loss of magnitude
    assert output_torque_dip(t, np.full_like(t, 300.0), 1.2, 2.2) == 0.0
    assert math.isnan(output_torque_dip(t, np.zeros_like(t), 1.2, 2.2))
    assert output_torque_loss(t, tau, 1.2, 2.2) == pytest.approx(0.3 * tau[0], rel=1e-5)  # the dip in N m
    coast = np.where((t > 1.4) & (t < 1.6), 250.0, -60.0)  # a power-off shift: -60 N m coast, a 250 N m push
    assert output_torque_loss(t, coast, 1.2, 2.2) == pytest.approx(310.0)  # the engine braking lost, in N m


# --- clutch energy --------------------------------------------------------------------------


def _clutch_run(**extra) -> Results:
    t = np.linspace(0.0, 1.0, 1001)
    slip = np.clip(50.0 * (1.0 - (t - 0.3) / 0.4), 0.0, 50.0)  # 50 rad/s until 0.3 s, zero at 0.7 s
    slip[t < 0.3] = 0.0  # engages at 0.3 s: slip jumps to 50 rad/s, then decays linearly
    signals = {"tau_Cl2": np.full_like(t, 100.0), "w_Cl2": slip, **extra}
    return Results(t, signals, units={"tau_Cl2": "N*m", "w_Cl2": "rad/s"})


def test_clutch_energy_is_triangle_area():
    r = _clutch_run()
    expected = 100.0 * 50.0 * 0.4 / 2  # 1000 J
    # trapezoid over the sampled jump at 0.3 s adds half a step of the jump
    assert clutch_energy(r, ["Cl2"], window=(0.3, 1.0)) == {"Cl2": pytest.approx(expected, rel=1e-9)}
    assert friction_energy(r.time, r["tau_Cl2"], r["w_Cl2"], window=(0.3, 1.0)) == pytest.approx(expected)
    t = np.array([0.0, 0.4])
    assert friction_energy(t, [100.0, 100.0], [50.0, 0.0]) == pytest.approx(expected)
    np.testing.assert_allclose(clutch_power(r, "Cl2").max(), 100.0 * 50.0)


def test_clutch_power_lookup_order():
    r = _clutch_run()
    heat = clutch_power(r, "Cl2")
    r2 = Results(r.time, {"P_heat_Cl2": 2 * heat, "P_Cl2": np.full_like(heat, 5.0)}, units={"P_Cl2": "bar"})
    np.testing.assert_allclose(clutch_power(r2, "Cl2"), 2 * heat)
    r3 = Results(
        r.time,
        {"P_Cl2": np.full_like(heat, 5.0), "e(Cl2)": np.ones_like(heat), "f(Cl2)": -heat},
        units={"P_Cl2": "bar"},
    )
    np.testing.assert_allclose(clutch_power(r3, "Cl2"), heat)  # the pressure in bar is not taken for a power
    with pytest.raises(UnknownSignalError, match=r"shift element 'Cl4': need 'P_heat_Cl4' or 'P_Cl4'.*'tau_Cl4'"):
        clutch_power(r, "Cl4")


# --- constraints ----------------------------------------------------------------------------


def test_constraint_violations_count_samples():
    r = Results(np.arange(6.0), {"x": [0.0, 1.1, 0.5, -0.2, np.nan, 0.0], "y": [0, 0, 0, 0, 0, 9.0]})
    assert constraint_violations(r, {"x": (0.0, 1.0)}) == 3
    assert constraint_violations(r, {"x": (0.0, 1.0), "y": (None, 5.0)}) == 4
    assert constraint_violations(r, {"x": (0.0, 1.0)}, tol=0.15) == 2
    assert constraint_violations(r, {"x": (0.0, 1.0)}, window=(2.0, 3.0)) == 1
    with pytest.raises(UnknownSignalError, match="'z'"):
        constraint_violations(r, {"z": (0.0, 1.0)})


def test_a_bound_may_be_another_signal():
    # the engine torque against the full-load torque at its present speed (it moves in a shift)
    r = Results(np.arange(5.0), {"tau": [100.0, 200.0, 251.0, 240.0, 300.0],
                                 "full": [250.0, 250.0, 250.0, 230.0, np.nan]})
    assert constraint_violations(r, {"tau": (None, "full")}) == 3  # 251 > 250, 240 > 230, a NaN bound
    assert constraint_violations(r, {"tau": ("full", None)}) == 3  # 100 and 200 below, a NaN bound
    with pytest.raises(UnknownSignalError, match="'limit'"):
        constraint_violations(r, {"tau": (None, "limit")})


def test_a_bound_may_be_an_array_of_samples():
    # the engine's cut at most 80 % of the torque it gives at that sample (its demand moves with its speed)
    demand = np.array([100.0, 120.0, 140.0, 90.0])
    r = Results(np.arange(4.0), {"cut": [80.0, 90.0, 113.0, 80.0]})
    assert constraint_violations(r, {"cut": (None, 0.8 * demand)}) == 2  # 113 > 112, 80 > 72
    assert constraint_violations(r, {"cut": (None, 0.8 * demand)}, tol=10.0) == 0
    with pytest.raises(MetricsError, match=r"one value per sample \(4\), found shape \(3,\)"):
        constraint_violations(r, {"cut": (None, demand[:3])})


# --- the summary ----------------------------------------------------------------------------


def _shift_results() -> Results:
    # 1 ms samples with the event instant 1.5 s recorded twice (before / after the clutch starts slipping)
    t = np.concatenate([np.linspace(0.0, 1.5, 1501), np.linspace(1.5, 3.0, 1501)])
    a = 0.5 + 0.2 * np.sin(2 * np.pi * 1.0 * t)
    tau = np.full_like(t, 300.0)
    dip = (t >= 1.2) & (t <= 1.5)
    tau[dip] = 300.0 - 60.0 * np.sin(np.pi * (t[dip] - 1.2) / 0.3)  # 20 % dip
    slip = np.where(np.arange(t.size) >= 1501, np.clip(40.0 * (2.0 - t) / 0.5, 0.0, None), 0.0)
    return Results(
        t,
        {"a_vehicle": a, "tau_out": tau, "tau_Cl2": np.full_like(t, 150.0), "w_Cl2": slip},
        units={"a_vehicle": "m/s^2", "tau_out": "N*m"},
        phases=UPSHIFT,
        metadata={"solver_failures": 2, "clutch_elements": ("Cl2",)},
    )


def test_the_metrics_know_no_gearbox():
    """Without the shift elements given or recorded the clutch energy is an error, not a guess of names."""
    r = _shift_results()
    bare = Results(r.time, r.signals, units=r.units, phases=r.phases, metadata={"solver_failures": 2})
    with pytest.raises(MetricsError, match="the clutch energy needs the shift elements"):
        compute_metrics(bare)
    assert compute_metrics(bare, clutch_elements=["Cl2"]).clutch_energy_J > 0


def test_compute_metrics_on_synthetic_shift():
    m = compute_metrics(_shift_results(), bounds={"tau_out": (250.0, None)})
    assert isinstance(m, ShiftMetrics)
    d = m.as_dict()
    assert list(d) == [
        "torque_phase_s", "speed_phase_s", "shift_time_s", "peak_jerk_mps3", "rms_jerk_mps3", "vdv_mps175",
        "clutch_energy_J", "clutch_energy_by_element_J", "output_torque_dip_pct", "output_torque_dip_Nm",
        "constraint_violations", "solver_failures", "peak_clutch_power_W", "jerk_filter", "completed", "failure_reason",
    ]  # fmt: skip
    assert d["completed"] is True and d["failure_reason"] is None
    assert d["torque_phase_s"] == pytest.approx(0.3)
    assert d["speed_phase_s"] == pytest.approx(0.5)
    assert d["shift_time_s"] == pytest.approx(0.8)
    gain = 1 / (1 + (1.0 / 10.0) ** 4)
    # window 1.0 .. 2.2 s contains a jerk maximum of 0.2*2π*cos at t = 2 s
    assert d["peak_jerk_mps3"] == pytest.approx(0.2 * 2 * np.pi * gain, rel=1e-3)
    assert 0 < d["rms_jerk_mps3"] < d["peak_jerk_mps3"]
    assert d["vdv_mps175"] > 0
    assert d["clutch_energy_by_element_J"] == {"Cl2": pytest.approx(150.0 * 40.0 * 0.5 / 2, rel=1e-9)}
    assert d["clutch_energy_J"] == pytest.approx(1500.0, rel=1e-6)
    assert d["peak_clutch_power_W"] == pytest.approx(150.0 * 40.0)
    assert d["output_torque_dip_pct"] == pytest.approx(20.0, rel=1e-4)
    assert d["constraint_violations"] > 0  # torque below 250 N m in the middle of the dip
    assert d["solver_failures"] == 2
    assert d["jerk_filter"] == "butterworth-2 10 Hz zero-phase"
    assert compute_metrics(_shift_results(), jerk_cutoff_hz=5.0).jerk_filter == "butterworth-2 5 Hz zero-phase"


def test_compute_metrics_missing_signals():
    r = _shift_results()
    with pytest.raises(UnknownSignalError, match=r"unknown signal 'a_x'"):
        compute_metrics(r, vehicle_acceleration="a_x")
    with pytest.raises(UnknownSignalError, match=r"shift element 'Br1'"):
        compute_metrics(r, clutch_elements=["Br1"])
    m = compute_metrics(r, vehicle_acceleration=None, output_torque=None, clutch_elements=())
    assert math.isnan(m.peak_jerk_mps3) and math.isnan(m.vdv_mps175) and math.isnan(m.output_torque_dip_pct)
    assert math.isnan(m.clutch_energy_J) and m.clutch_energy_by_element_J == {}


# --- completion: a failed shift is a failed shift ------------------------------------------------


def _with_switches(*switches):
    r = _shift_results()
    return Results(r.time, r.signals, units=r.units, phases=r.phases, metadata=r.metadata,
                   mode_switches=[dict(time=t, element=e, old=o, new=n, reason="") for t, e, o, n in switches])


def test_a_shift_whose_oncoming_element_never_locks_is_failed():
    r = _with_switches((1.2, "Cl3", "locked", "slipping"))
    m = compute_metrics(r, oncoming="Cl1")
    assert m.completed is False
    assert m.failure_reason == "oncoming element Cl1 never locked within 3 s"
    assert m.as_dict()["completed"] is False
    assert oncoming_lock_failure(r, "gearbox.Cl1") == "oncoming element gearbox.Cl1 never locked within 3 s"


def test_the_oncoming_element_comes_from_the_metadata_and_may_carry_a_prefix():
    r = _with_switches((1.2, "Cl3", "locked", "slipping"), (1.9, "gearbox.Cl1", "slipping", "locked"))
    meta = Results(r.time, r.signals, units=r.units, phases=r.phases, mode_switches=r.mode_switches,
                   metadata={**r.metadata, "oncoming": "Cl1"})
    m = compute_metrics(meta)
    assert m.completed and m.failure_reason is None
    unlocked = Results(r.time, r.signals, units=r.units, phases=r.phases,
                       metadata={"oncoming": "Cl1", "clutch_elements": ("Cl2",)})
    assert not compute_metrics(unlocked).completed


def test_an_oncoming_element_that_breaks_loose_again_is_a_failed_shift():
    r = _with_switches((1.9, "Cl1", "slipping", "locked"), (2.4, "Cl1", "locked", "slipping"))
    reason = compute_metrics(r, oncoming="Cl1").failure_reason
    assert reason == ("oncoming element Cl1 locked at 1.900 s but broke loose at 2.400 s and was still slipping at "
                      "the end (3 s)")
    relocked = _with_switches((1.9, "Cl1", "slipping", "locked"), (2.4, "Cl1", "locked", "slipping"),
                              (2.6, "Cl1", "slipping", "locked"))
    assert compute_metrics(relocked, oncoming="Cl1").completed


def test_a_non_finite_metric_fails_the_shift_and_is_named():
    r = _shift_results()
    m = compute_metrics(r, output_torque=None)
    assert not m.completed
    assert m.failure_reason == "metrics output_torque_dip_pct, output_torque_dip_Nm are not finite numbers"
    both = compute_metrics(r, output_torque=None, oncoming="Cl1")
    assert both.failure_reason == ("oncoming element Cl1 never locked within 3 s; metrics output_torque_dip_pct, "
                                   "output_torque_dip_Nm are not finite numbers")


def test_non_finite_metrics_looks_into_per_element_energies_and_skips_flags():
    values = {"a": 1.0, "b": math.inf, "c": {"Cl1": 2.0, "Cl2": math.nan}, "completed": True, "n": 3,
              "failure_reason": None, "jerk_filter": "x", "d": np.float64(np.nan)}
    assert non_finite_metrics(values) == ["b", "c.Cl2", "d"]
    assert completion(_shift_results(), {"x": 1.0}) == {"completed": True, "failure_reason": None}
    assert completion(_shift_results(), {"x": math.nan})["failure_reason"] == "metric x is not a finite number"
    two = completion(_shift_results(), {"x": math.nan, "y": -math.inf})
    assert two["failure_reason"] == "metrics x, y are not finite numbers"


def test_shift_metrics_flag_and_reason_must_agree():
    nan = math.nan
    with pytest.raises(MetricsError, match="needs a failure_reason"):
        ShiftMetrics(nan, nan, nan, nan, nan, nan, nan, completed=False)
    with pytest.raises(MetricsError, match="a completed shift has no failure reason"):
        ShiftMetrics(1, 1, 1, 1, 1, 1, 1, failure_reason="x")


def test_torque_response_of_a_cosine_rise_and_of_a_fall():
    # a rise from 100 to 300 N m as (1 - cos)/2 over [1, 2] s reaches 90 % of the change at
    # t = 1 + acos(1 - 2 * 0.9) / pi (= 1.795 s); a fall is measured the same way, by magnitude
    t = np.linspace(0.0, 4.0, 40001)
    r = np.clip(t - 1.0, 0.0, 1.0)
    rise = 100.0 + 200.0 * 0.5 * (1.0 - np.cos(np.pi * r))
    expected = math.acos(1.0 - 2.0 * 0.9) / math.pi
    assert torque_response(t, rise, 0.5) == pytest.approx(0.5 + expected, abs=2e-4)
    assert torque_response(t, 400.0 - rise, 0.5) == pytest.approx(0.5 + expected, abs=2e-4)
    assert torque_response(t, rise, 0.5, fraction=0.5) == pytest.approx(1.0, abs=2e-4)
    assert math.isnan(torque_response(t, np.full_like(t, 50.0), 0.5))  # no change, no response


def test_torque_response_counts_from_its_start_only():
    # a change over before the start is no response; one that starts later is timed from the start
    t = np.linspace(0.0, 3.0, 3001)
    step = np.where(t < 0.5, 0.0, 100.0)
    assert math.isnan(torque_response(t, step, 1.0))
    assert torque_response(t, step, 0.2) == pytest.approx(0.3, abs=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    ({"fraction": 0.0}, r"fraction must be in \(0, 1\], found 0.0"),
    ({"fraction": 1.5}, "fraction must be in"),
    ({"final_window_s": 0.0}, "final_window_s must be positive, found 0.0"),
])
def test_torque_response_refuses_bad_settings(kwargs, match):
    with pytest.raises(MetricsError, match=match):
        torque_response([0.0, 1.0], [0.0, 1.0], 0.0, **kwargs)
