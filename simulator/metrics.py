"""Shift-quality metrics of a simulated gear shift: phase durations, jerk, VDV, torque dip, clutch energy.

Everything is computed from a :class:`~simulator.results.Results` by :func:`compute_metrics`, which
returns a frozen :class:`ShiftMetrics`; the building blocks take plain arrays and can be used alone.

Conventions
-----------
* Phases are the :class:`~simulator.results.Phase` list of the results (``PREP``, ``TORQUE``,
  ``SPEED``, ``REINST``).  A phase that occurs several times contributes the sum of its durations.
* The **shift time** runs from the start of the first ``TORQUE`` or ``SPEED`` phase (the first
  phase after the preparation / filling) to the end of the last ``TORQUE`` or ``SPEED`` phase.
  For an upshift (torque phase, then speed phase) this is the end of the speed synchronisation;
  for a power-on downshift (speed phase first) it includes the torque hand-over that follows.
  Neither the filling (``PREP``) nor the torque reinstatement (``REINST``) is counted.
* The **evaluation window** of jerk, VDV, clutch energy, clutch power and constraint violations
  is, unless given, the span of all phases (first start to last end, ``PREP`` and ``REINST``
  included); without phases it is the whole record.  Filters always run over the whole record,
  so the window's edges see no filter start-up transient from the window itself.
* Filters need uniform sampling.  A uniformly sampled record (steps equal within 1e-6 relative)
  is used as it is; otherwise (variable steps, repeated event instants) signals are linearly
  interpolated onto a uniform grid at ``sample_rate_hz`` (default: the inverse of the median
  positive step), keeping the post-event value at repeated instants.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _iir as sps  # scipy.signal's routines without its 0.7 s import (simulator._iir)
from .results import Phase, Results, ResultsError, UnknownSignalError, interpolate

__all__ = [
    "ISO2631_WD",
    "MetricsError",
    "ShiftMetrics",
    "clutch_energy",
    "clutch_power",
    "completion",
    "compute_metrics",
    "constraint_violations",
    "failure_reasons",
    "frequency_weighted",
    "friction_energy",
    "jerk",
    "jerk_filter_label",
    "jerk_sampling_error",
    "non_finite_metrics",
    "oncoming_lock_failure",
    "output_torque_dip",
    "output_torque_loss",
    "peak_abs",
    "peak_clutch_power",
    "phase_duration",
    "rms",
    "shift_time",
    "shift_window",
    "torque_response",
    "vdv",
    "wd_frequency_response",
    "wd_sos",
]


ISO2631_WD = {"f1": 0.4, "Q1": 1 / math.sqrt(2), "f2": 100.0, "Q2": 1 / math.sqrt(2), "f3": 2.0, "f4": 2.0, "Q4": 0.63}
"""ISO 2631-1:1997 Table A.2 parameters of the Wd weighting [Hz and dimensionless]."""

_SHIFT_PHASES = ("TORQUE", "SPEED")
_POWER_UNITS = ("", "W")


class MetricsError(ResultsError):
    """A metric cannot be computed from the given data (a ``ValueError``)."""


# ---------------------------------------------------------------------------------------------
# sampling helpers
# ---------------------------------------------------------------------------------------------


def _arrays(time: Any, x: Any, name: str = "signal") -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(time, dtype=float)
    y = np.asarray(x, dtype=float)
    if t.ndim != 1 or y.shape != t.shape:
        raise MetricsError(f"{name}: time and values must be 1-D of equal length, got {t.shape} and {y.shape}")
    if t.size < 2:
        raise MetricsError(f"{name}: at least 2 samples are needed, got {t.size}")
    if np.any(np.diff(t) < 0):
        raise MetricsError(f"{name}: time must be non-decreasing")
    return t, y


def _uniform(t: np.ndarray, y: np.ndarray, sample_rate_hz: float | None) -> tuple[np.ndarray, np.ndarray, float]:
    """``(t_u, y_u, fs)``: the samples on a uniform grid (unchanged if already uniform at that rate)."""
    d = np.diff(t)
    span = t[-1] - t[0]
    if span <= 0:
        raise MetricsError("the record has zero duration")
    uniform = bool(np.all(d > 0) and (d.max() - d.min()) <= 1e-6 * d.mean())
    native = (t.size - 1) / span if uniform else None
    if sample_rate_hz is None:
        if uniform:
            return t, y, float(native)
        sample_rate_hz = 1.0 / float(np.median(d[d > 0]))
    fs = float(sample_rate_hz)
    if not fs > 0:
        raise MetricsError(f"sample rate must be positive, got {fs}")
    if native is not None and abs(native - fs) <= 1e-6 * fs:
        return t, y, float(native)
    n = math.floor(span * fs * (1 + 1e-12) + 1e-9) + 1
    tu = t[0] + np.arange(n) / fs
    return tu, interpolate(t, y, tu), fs


def _window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    a, b = window
    return (t >= a) & (t <= b)


def _integrate(t: np.ndarray, y: np.ndarray, window: tuple[float, float] | None) -> float:
    """Trapezoidal ``∫ y dt`` over ``window`` (clipped to the record), endpoints interpolated."""
    if window is None:
        return float(np.trapezoid(y, t))
    a, b = max(float(window[0]), t[0]), min(float(window[1]), t[-1])
    if b <= a:
        return 0.0
    inner = (t > a) & (t < b)
    tt = np.concatenate([[a], t[inner], [b]])
    yy = np.concatenate([interpolate(t, y, [a]), y[inner], interpolate(t, y, [b], side="left")])
    return float(np.trapezoid(yy, tt))


def _window_mean(t: np.ndarray, y: np.ndarray, a: float, b: float) -> float:
    """Time-mean of ``y`` over ``[a, b]`` (:func:`_integrate`), or its value at ``b`` when the window is empty."""
    return _integrate(t, y, (a, b)) / (b - a) if b > a else float(interpolate(t, y, [b])[0])


def peak_abs(time: Any, x: Any, window: tuple[float, float] | None = None) -> float:
    """``max |x(t)|`` over the samples with ``t`` in ``window`` (NaN if there are none)."""
    t, y = np.asarray(time, dtype=float), np.asarray(x, dtype=float)
    sel = y[_window_mask(t, window)]
    return float(np.max(np.abs(sel))) if sel.size else math.nan


def rms(time: Any, x: Any, window: tuple[float, float] | None = None) -> float:
    r"""Time-averaged RMS :math:`\sqrt{\frac{1}{T}\int_W x^2\,dt}` over ``window`` (default: the record).

    The integral is trapezoidal; :math:`T` is the window's duration (clipped to the record).
    """
    t, y = _arrays(time, x, "rms")
    a = t[0] if window is None else max(float(window[0]), t[0])
    b = t[-1] if window is None else min(float(window[1]), t[-1])
    if b <= a:
        return math.nan
    return math.sqrt(_integrate(t, y * y, (a, b)) / (b - a))


# ---------------------------------------------------------------------------------------------
# jerk
# ---------------------------------------------------------------------------------------------


def jerk_sampling_error(dt: float, cutoff_hz: float = 10.0) -> str | None:
    r"""Why a record sampled every ``dt`` seconds cannot be filtered at ``cutoff_hz`` for the jerk, or None.

    The Butterworth cut-off must lie strictly below the Nyquist frequency :math:`1/(2\,dt)`;
    call this before a simulation to refuse a sample time the jerk metric cannot use.

    Parameters
    ----------
    dt : float
        Sample time [s], > 0.
    cutoff_hz : float
        Jerk filter cut-off [Hz].

    Returns
    -------
    str or None
        The message (cut-off, sample rate, Nyquist frequency and the largest usable ``dt``).
    """
    if not (math.isfinite(dt) and dt > 0):
        return f"the sample time must be a positive finite number [s], found {dt!r}"
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
        return f"the jerk cut-off must be a positive finite frequency [Hz], found {cutoff_hz!r}"
    fs = 1.0 / dt
    if cutoff_hz < fs / 2:
        return None
    return (f"jerk cut-off {cutoff_hz:g} Hz must be below the Nyquist frequency {fs / 2:g} Hz of the sample time "
            f"{dt:g} s ({fs:g} Hz sample rate); use a sample time below {1 / (2 * cutoff_hz):g} s")


def jerk_filter_label(cutoff_hz: float, order: int = 2) -> str:
    """The jerk filter as reported in :attr:`ShiftMetrics.jerk_filter`: ``"butterworth-2 10 Hz zero-phase"``."""
    return f"butterworth-{order} {cutoff_hz:g} Hz zero-phase"


def jerk(
    time: Any,
    acceleration: Any,
    *,
    cutoff_hz: float = 10.0,
    order: int = 2,
    sample_rate_hz: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Low-pass filtered jerk :math:`j = \mathrm{d}a/\mathrm{d}t` [m/s^3] of an acceleration [m/s^2].

    The acceleration is filtered with an ``order``-th order Butterworth low-pass at ``cutoff_hz``
    applied forwards and backwards (``scipy.signal.sosfiltfilt``: zero phase, magnitude
    :math:`|H(f)|^2 = 1/(1 + (f/f_c)^{2N})`, so -6 dB at :math:`f_c`), then differentiated with
    second-order central differences (``numpy.gradient``).  Both steps are linear, so this equals
    filtering the raw derivative.  The record is extended at both ends by an odd (point-symmetric)
    reflection of ``3 fs / cutoff_hz`` samples (``3 / cutoff_hz`` seconds) before filtering, which
    keeps ramps exact up to the edges.

    Parameters
    ----------
    time, acceleration : array_like, shape (n,)
        Time [s] (non-decreasing) and vehicle acceleration [m/s^2].
    cutoff_hz : float
        Filter cut-off [Hz]; must be below the Nyquist frequency.
    order : int
        Butterworth order :math:`N` of the single pass.
    sample_rate_hz : float, optional
        Resampling rate for non-uniform data (see the module notes).

    Returns
    -------
    t, j : ndarray
        The uniform time grid [s] and the filtered jerk on it [m/s^3].

    Raises
    ------
    MetricsError
        Too few samples, or ``cutoff_hz`` not below the Nyquist frequency.
    """
    t, a = _arrays(time, acceleration, "jerk")
    tu, au, fs = _uniform(t, a, sample_rate_hz)
    problem = jerk_sampling_error(1.0 / fs, cutoff_hz)
    if problem:
        raise MetricsError(problem)
    sos = sps.butter_lowpass_sos(order, cutoff_hz, fs)
    # odd extension over ~30 filter time constants, so the edges carry no start-up transient
    padlen = min(max(3 * (2 * len(sos) + 1), math.ceil(3 * fs / cutoff_hz)), au.size - 1)
    af = sps.sosfiltfilt(sos, au, padlen=padlen)
    return tu, np.gradient(af, 1.0 / fs)


# ---------------------------------------------------------------------------------------------
# ISO 2631-1 Wd weighting and VDV
# ---------------------------------------------------------------------------------------------


def wd_frequency_response(f: Any) -> np.ndarray:
    r"""Complex frequency response of the ISO 2631-1 Wd weighting (continuous, Annex A) at ``f`` [Hz].

    :math:`H(s) = H_h(s)\,H_l(s)\,H_t(s)` with :math:`\omega_i = 2\pi f_i` and (Table A.2, Wd):

    * band-limiting high-pass, :math:`f_1 = 0.4` Hz, :math:`Q_1 = 1/\sqrt2`:
      :math:`H_h = s^2 / (s^2 + \omega_1 s/Q_1 + \omega_1^2)`;
    * band-limiting low-pass, :math:`f_2 = 100` Hz, :math:`Q_2 = 1/\sqrt2`:
      :math:`H_l = \omega_2^2 / (s^2 + \omega_2 s/Q_2 + \omega_2^2)`;
    * acceleration-velocity transition, :math:`f_3 = f_4 = 2` Hz, :math:`Q_4 = 0.63`:
      :math:`H_t = (1 + s/\omega_3) / (1 + s/(Q_4\omega_4) + s^2/\omega_4^2)`;
    * no upward step (:math:`f_5 = f_6 = \infty`).

    Nominal magnitudes (ISO 2631-1 Table 3): 1.011 at 1 Hz, 0.890 at 2 Hz, 0.512 at 4 Hz,
    0.253 at 8 Hz, 0.125 at 16 Hz.  Wd applies to x- and y-axis (horizontal) vibration of a
    seated person, i.e. the longitudinal acceleration of a vehicle occupant.
    """
    s = 2j * np.pi * np.asarray(f, dtype=float)
    p = ISO2631_WD
    w1, w2, w3, w4 = (2 * np.pi * p[k] for k in ("f1", "f2", "f3", "f4"))
    hh = s**2 / (s**2 + w1 * s / p["Q1"] + w1**2)
    hl = w2**2 / (s**2 + w2 * s / p["Q2"] + w2**2)
    ht = (1 + s / w3) / (1 + s / (p["Q4"] * w4) + s**2 / w4**2)
    return hh * hl * ht


def _bilinear_section(b: Sequence[float], a: Sequence[float], fs: float) -> np.ndarray:
    bz, az = sps.bilinear(b, a, fs)
    bz = np.pad(np.atleast_1d(bz), (0, 3 - np.size(bz)))
    az = np.pad(np.atleast_1d(az), (0, 3 - np.size(az)))
    return np.concatenate([bz / az[0], az / az[0]])


def wd_sos(fs: float) -> np.ndarray:
    """Second-order sections of the Wd weighting discretised at ``fs`` [Hz] by the bilinear transform.

    Each section of :func:`wd_frequency_response` is discretised separately with its
    characteristic frequency pre-warped, :math:`\\omega' = 2 f_s \\tan(\\omega / (2 f_s))`, so the
    corner frequencies are exact.  The band-limiting low-pass (100 Hz) is left out when it is
    not below 0.95 times the Nyquist frequency (``fs`` < about 210 Hz): sampled data hold no
    content above Nyquist anyway, and the low-pass only changes the weighting above ~30 Hz.
    """
    fs = float(fs)
    p = ISO2631_WD

    def warp(f_hz: float) -> float:
        return 2 * fs * math.tan(math.pi * f_hz / fs)

    w1, w3, w4 = warp(p["f1"]), warp(p["f3"]), warp(p["f4"])
    sections = [_bilinear_section([1.0, 0.0, 0.0], [1.0, w1 / p["Q1"], w1**2], fs)]
    if p["f2"] < 0.95 * fs / 2:
        w2 = warp(p["f2"])
        sections.append(_bilinear_section([w2**2], [1.0, w2 / p["Q2"], w2**2], fs))
    sections.append(_bilinear_section([1 / w3, 1.0], [1 / w4**2, 1 / (p["Q4"] * w4), 1.0], fs))
    return np.vstack(sections)


def frequency_weighted(
    time: Any, acceleration: Any, *, sample_rate_hz: float | None = None, steady_start: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """The Wd frequency-weighted acceleration :math:`a_w` [m/s^2] (causal filter, as a real seat would feel it).

    Returns the uniform time grid [s] and :math:`a_w` on it.  With ``steady_start`` (default)
    the filter starts in the steady state of the first sample's acceleration, as if the car had
    been accelerating like that for ever (``scipy.signal.sosfilt_zi``; Wd has no DC gain, so a
    record that starts at a steady 2 m/s^2 starts at :math:`a_w = 0`).  ``False`` starts the
    filter at rest: a record that does not start at zero acceleration then begins with the
    0.4 Hz high-pass's start-up transient, which dominates the VDV of a shift from a steady
    acceleration (the simulator's records before 2026-12-13 were scored that way).
    """
    t, a = _arrays(time, acceleration, "frequency_weighted")
    tu, au, fs = _uniform(t, a, sample_rate_hz)
    sos = wd_sos(fs)
    if not steady_start or au.size == 0:
        return tu, sps.sosfilt(sos, au)
    aw, _ = sps.sosfilt(sos, au, zi=sps.sosfilt_zi(sos) * au[0])
    return tu, aw


def vdv(
    time: Any,
    acceleration: Any,
    *,
    window: tuple[float, float] | None = None,
    sample_rate_hz: float | None = None,
    k: float = 1.0,
    steady_start: bool = True,
) -> float:
    r"""Vibration dose value :math:`\mathrm{VDV} = \left(\int_W (k\,a_w(t))^4\,dt\right)^{1/4}` [m/s^1.75].

    :math:`a_w` is the acceleration weighted with Wd (:func:`frequency_weighted`, filtered over the
    whole record), integrated trapezoidally over ``window`` (default: the whole record).  ISO
    2631-1 §7.2.3 multiplies x-axis values by :math:`k = 1.4` for health assessment; the default
    :math:`k = 1` gives the plain weighted axis value.  ``steady_start``: see
    :func:`frequency_weighted`.

    For :math:`a = A\sin(2\pi f t)` in steady state,
    :math:`\mathrm{VDV} = k\,|W_d(f)|\,A\,(3T/8)^{1/4}` over a whole number of half periods of
    duration :math:`T`.
    """
    tu, aw = frequency_weighted(time, acceleration, sample_rate_hz=sample_rate_hz, steady_start=steady_start)
    return float(_integrate(tu, (k * aw) ** 4, window) ** 0.25)


# ---------------------------------------------------------------------------------------------
# phases, torque dip
# ---------------------------------------------------------------------------------------------


def _phases(source: Results | Iterable[Phase]) -> tuple[Phase, ...]:
    return source.phases if isinstance(source, Results) else tuple(source)


def phase_duration(source: Results | Iterable[Phase], name: str) -> float:
    """Total duration [s] of the phases called ``name`` (NaN if there is none)."""
    durations = [p.duration for p in _phases(source) if p.name == name]
    return float(sum(durations)) if durations else math.nan


def shift_window(source: Results | Iterable[Phase]) -> tuple[float, float] | None:
    """``(first start, last end)`` of the ``TORQUE`` and ``SPEED`` phases [s], or None."""
    core = [p for p in _phases(source) if p.name in _SHIFT_PHASES]
    if not core:
        return None
    return min(p.start for p in core), max(p.end for p in core)


def shift_time(source: Results | Iterable[Phase]) -> float:
    """Shift time [s]: from the first ``TORQUE``/``SPEED`` start to the last ``TORQUE``/``SPEED`` end.

    See the module notes for the reasoning; NaN if neither phase is present.
    """
    w = shift_window(source)
    return math.nan if w is None else w[1] - w[0]


def _all_phases_window(phases: Sequence[Phase]) -> tuple[float, float] | None:
    if not phases:
        return None
    return min(p.start for p in phases), max(p.end for p in phases)


def output_torque_dip(
    time: Any,
    torque: Any,
    start: float,
    end: float,
    *,
    reference_window_s: float = 0.1,
) -> float:
    r"""Output-torque dip [%]: the largest loss of output torque during ``[start, end]`` relative to before.

    .. math::
        \mathrm{dip} = 100\,\max\Bigl(0,\ \max_{t \in [t_s, t_e]} \bigl(1 - T(t)/T_\mathrm{ref}\bigr)\Bigr)

    with :math:`T_\mathrm{ref}` the time-mean of the torque over
    ``[start - reference_window_s, start]`` (clipped to the record; the sample at ``start`` if
    the window is empty).  For positive (traction) torque this is
    :math:`100\,(T_\mathrm{ref} - \min T)/T_\mathrm{ref}`; for negative (coast) torque it is the
    loss of magnitude, sign reversal included.  A torque that never falls below the reference
    gives 0; a zero reference gives NaN.
    """
    t, y = _arrays(time, torque, "output_torque_dip")
    start, end = float(start), float(end)
    ref = _window_mean(t, y, max(start - float(reference_window_s), t[0]), start)
    if ref == 0 or not math.isfinite(ref):
        return math.nan
    during = y[(t >= start) & (t <= end)]
    if during.size == 0:
        return math.nan
    return float(100.0 * max(0.0, float(np.max(1.0 - during / ref))))


def torque_response(
    time: Any,
    torque: Any,
    start: float,
    *,
    fraction: float = 0.9,
    final_window_s: float = 0.2,
) -> float:
    r"""Time [s] from ``start`` until the output torque first covers ``fraction`` of its change to its final level.

    .. math::
        t_r = \min\{t \ge t_s : \sigma\,(T(t) - T_0) \ge f\,|T_\infty - T_0|\} - t_s,
        \qquad \sigma = \operatorname{sgn}(T_\infty - T_0),

    with :math:`T_0` the torque at ``start`` (interpolated), :math:`T_\infty` its time-mean over
    the last ``final_window_s`` of the record and :math:`f` = ``fraction``.  The response of a
    kick-down: from the shift command to the new gear's torque at the wheels (90 % of it by
    default).  NaN when the torque does not change (:math:`T_\infty = T_0`) or never gets there
    within the record.

    Raises
    ------
    MetricsError
        For a ``fraction`` outside (0, 1] or a non-positive ``final_window_s``.
    """
    t, y = _arrays(time, torque, "torque_response")
    if not 0.0 < fraction <= 1.0:
        raise MetricsError(f"torque_response: fraction must be in (0, 1], found {fraction!r}")
    if not final_window_s > 0.0:
        raise MetricsError(f"torque_response: final_window_s must be positive, found {final_window_s!r}")
    start = float(start)
    final = _window_mean(t, y, max(t[-1] - float(final_window_s), t[0]), float(t[-1]))
    initial = float(interpolate(t, y, [start])[0])
    change = final - initial
    if change == 0.0 or not math.isfinite(change):
        return math.nan
    after = t >= start
    reached = np.nonzero(after & (math.copysign(1.0, change) * (y - initial) >= fraction * abs(change)))[0]
    return float(t[reached[0]] - start) if reached.size else math.nan


def output_torque_loss(
    time: Any,
    torque: Any,
    start: float,
    end: float,
    *,
    reference_window_s: float = 0.1,
) -> float:
    r"""Output-torque loss [N m]: how far the torque falls during ``[start, end]`` from its level before, in N m.

    .. math::
        \Delta T = \max\Bigl(0,\ \max_{t \in [t_s, t_e]} s\,\bigl(T_\mathrm{ref} - T(t)\bigr)\Bigr),
        \qquad s = \begin{cases} +1 & T_\mathrm{ref} \ge 0 \\ -1 & T_\mathrm{ref} < 0 \end{cases}

    with :math:`T_\mathrm{ref}` as in :func:`output_torque_dip`.  This is the torque metric of
    power-off shifts, where the percentage of :func:`output_torque_dip` divides by a small coast
    torque (a few tens of N m) and reads several hundred per cent: in a coast shift the loss is
    the engine braking the driver loses, the output torque rising towards and past zero (a push),
    in N m; in a power-on shift it is the traction lost, the dip in N m.  A torque that never falls
    below (for coast: never rises above) the reference gives 0.
    """
    t, y = _arrays(time, torque, "output_torque_loss")
    start, end = float(start), float(end)
    ref = _window_mean(t, y, max(start - float(reference_window_s), t[0]), start)
    during = y[(t >= start) & (t <= end)]
    if during.size == 0 or not math.isfinite(ref):
        return math.nan
    sign = 1.0 if ref >= 0 else -1.0
    return float(max(0.0, float(np.max(sign * (ref - during)))))


# ---------------------------------------------------------------------------------------------
# clutch energy and power
# ---------------------------------------------------------------------------------------------


def friction_energy(time: Any, torque: Any, slip: Any, window: tuple[float, float] | None = None) -> float:
    r"""Friction (heat) energy :math:`E = \int_W |\tau\,\omega_\mathrm{slip}|\,dt` [J].

    ``torque`` [N m] and ``slip`` speed [rad/s] are sampled at ``time`` [s].

    Trapezoidal on the samples (exact for a piecewise-linear product), over ``window`` if given.
    """
    t, tau = _arrays(time, torque, "friction_energy")
    w = np.asarray(slip, dtype=float)
    if w.shape != t.shape:
        raise MetricsError(f"friction_energy: slip has shape {w.shape}, time {t.shape}")
    return _integrate(t, np.abs(tau * w), window)


def clutch_power(
    results: Results,
    element: str,
    *,
    power_templates: Sequence[str] = ("P_heat_{}", "P_{}"),
    pair_templates: Sequence[tuple[str, str]] = (("tau_{}", "w_{}"), ("e({})", "f({})")),
) -> np.ndarray:
    r"""Friction power :math:`|P(t)|` [W] of shift element ``element`` (e.g. ``"Cl1"``), per sample.

    The first match wins: a precomputed heat power ``P_heat_<el>`` or ``P_<el>`` (used only if
    its unit is ``"W"`` or unset, so a pressure ``P_<el>`` in bar is not taken for a power), else
    :math:`|\tau\,\omega|` from torque ``tau_<el>`` [N m] and slip speed ``w_<el>`` [rad/s], else
    from the bond-graph effort/flow outputs ``e(<el>)`` and ``f(<el>)``.  The name patterns are
    ``str.format`` templates and can be replaced.

    Raises
    ------
    UnknownSignalError
        If none of these signals is present (the message names the ones looked for).
    """
    for template in power_templates:
        name = template.format(element)
        if name in results.signals and results.units.get(name, "") in _POWER_UNITS:
            return np.abs(np.asarray(results[name], dtype=float))
    for torque_template, slip_template in pair_templates:
        tau, w = torque_template.format(element), slip_template.format(element)
        if tau in results.signals and w in results.signals:
            return np.abs(np.asarray(results[tau], dtype=float) * np.asarray(results[w], dtype=float))
    looked = " or ".join(repr(tpl.format(element)) for tpl in power_templates)
    pairs = " or ".join(f"{a.format(element)!r} and {b.format(element)!r}" for a, b in pair_templates)
    first = pair_templates[0][0].format(element) if pair_templates else element
    raise UnknownSignalError(
        first,
        results.names,
        message=f"no friction power for shift element {element!r}: need {looked} [W], or both {pairs}",
    )


def clutch_energy(
    results: Results,
    elements: Iterable[str],
    *,
    window: tuple[float, float] | None = None,
    **lookup: Any,
) -> dict[str, float]:
    """Friction energy [J] per shift element, :math:`\\int_W |P|\\,dt` with :func:`clutch_power`.

    ``lookup`` passes ``power_templates`` / ``pair_templates`` to
    :func:`clutch_power`.
    """
    return {el: _integrate(results.time, clutch_power(results, el, **lookup), window) for el in elements}


def peak_clutch_power(
    results: Results,
    elements: Iterable[str],
    *,
    window: tuple[float, float] | None = None,
    **lookup: Any,
) -> float:
    """Largest friction power [W] of any single element within ``window`` (NaN without elements)."""
    peaks = [peak_abs(results.time, clutch_power(results, el, **lookup), window) for el in elements]
    return float(max(peaks)) if peaks else math.nan


def _resolve_elements(results: Results, elements: Iterable[str] | None, lookup: Mapping[str, Any]) -> tuple[str, ...]:
    if elements is not None:
        return tuple(elements)
    declared = results.metadata.get("clutch_elements")
    if declared is not None:
        return tuple(declared)
    raise MetricsError("the clutch energy needs the shift elements: pass clutch_elements=[...] or record them as "
                       "metadata['clutch_elements'] (the simulator's results do)")


# ---------------------------------------------------------------------------------------------
# constraints
# ---------------------------------------------------------------------------------------------


def constraint_violations(
    results: Results,
    bounds: Mapping[str, tuple[float | str | np.ndarray | None, float | str | np.ndarray | None]],
    *,
    window: tuple[float, float] | None = None,
    tol: float = 0.0,
) -> int:
    """Number of samples (within ``window``) at which at least one bounded signal is out of bounds.

    ``bounds`` maps a signal to ``(lower, upper)``: each a number, the name of another signal (a
    bound that moves sample by sample, e.g. ``"tau_engine_full_load"``, the full-load torque at the
    engine's present speed, as the upper bound of ``"tau_engine"``), an array of one bound per
    sample (e.g. a share of another signal: the engine's cut limit, :math:`c_{max}` of its torque
    at that sample) or None for a one-sided bound; a sample violates when ``x < lower - tol`` or
    ``x > upper + tol`` or ``x`` (or a signal bound) is NaN.

    Raises
    ------
    UnknownSignalError
        If a bounded signal or a signal bound is missing.
    MetricsError
        If an array bound has not one value per sample.
    """
    mask = _window_mask(results.time, window)
    bad = np.zeros(results.time.shape, dtype=bool)
    for name, (lo, hi) in bounds.items():
        x = np.asarray(results[name], dtype=float)
        v = np.isnan(x)
        if lo is not None:
            lo = _bound_values(results, lo)
            v |= ~(x >= lo - tol)
        if hi is not None:
            hi = _bound_values(results, hi)
            v |= ~(x <= hi + tol)
        bad |= v
    return int(np.count_nonzero(bad & mask))


def _bound_values(results: Results, bound: float | str | np.ndarray) -> np.ndarray | float:
    """A bound as a number or, when it names a signal or is an array, one value per sample."""
    if isinstance(bound, str):
        return np.asarray(results[bound], dtype=float)
    if isinstance(bound, np.ndarray):
        if bound.shape != results.time.shape:
            raise MetricsError(f"a bound given as an array needs one value per sample ({results.time.size}), "
                               f"found shape {bound.shape}")
        return bound.astype(float)
    return float(bound)


# ---------------------------------------------------------------------------------------------
# completion: a failed shift is not a shift
# ---------------------------------------------------------------------------------------------


def _same_element(recorded: str, name: str) -> bool:
    """``"gearbox.Cl1"`` and ``"Cl1"`` name the same element (a prefix of the recorded name is ignored)."""
    return recorded == name or recorded.endswith("." + name) or name.endswith("." + recorded)


def oncoming_lock_failure(results: Results, oncoming: str) -> str | None:
    """Why the oncoming element of a shift is not locked at the end of the record, or None if it is.

    The shift is complete when the last mode switch of ``oncoming`` (``"Cl1"`` or
    ``"gearbox.Cl1"``) locked it: never locked, or broken loose again and still slipping at
    the end, is a failed shift.

    Parameters
    ----------
    results : Results
        The run; its ``mode_switches`` carry ``element``, ``old``, ``new`` and ``time`` [s].
    oncoming : str
        The element the shift must lock.

    Returns
    -------
    str or None
        E.g. ``"oncoming element Cl1 never locked within 3 s"``.
    """
    span = float(results.time[-1] - results.time[0])
    own = [sw for sw in results.mode_switches if _same_element(sw.element, oncoming)]
    locks = [sw for sw in own if sw.new == "locked"]
    if not locks:
        return f"oncoming element {oncoming} never locked within {span:g} s"
    last = own[-1]
    if last.new == "locked":
        return None
    return (f"oncoming element {oncoming} locked at {locks[-1].time:.3f} s but broke loose at {last.time:.3f} s and "
            f"was still slipping at the end ({float(results.time[-1]):g} s)")


def non_finite_metrics(values: Mapping[str, Any]) -> list[str]:
    """Names of the metrics in ``values`` that are NaN or infinite (per-element ones as ``key.element``).

    Booleans, strings and None are not metrics and are skipped.
    """
    bad = []
    for key, value in values.items():
        if isinstance(value, Mapping):
            bad.extend(f"{key}.{k}" for k in non_finite_metrics(value))
        elif isinstance(value, int | float | np.number) and not isinstance(value, bool | np.bool_):
            if not math.isfinite(float(value)):
                bad.append(key)
    return bad


def failure_reasons(results: Results, values: Mapping[str, Any], oncoming: str | None = None) -> list[str]:
    """Every reason the shift of ``results`` with metrics ``values`` failed (empty: it completed).

    The oncoming element did not end locked (:func:`oncoming_lock_failure`, when ``oncoming``
    is given), or metrics are not finite (:func:`non_finite_metrics`): a NaN or infinite metric
    is never reported as a number of a completed shift.
    """
    reasons = []
    if oncoming is not None:
        lock = oncoming_lock_failure(results, oncoming)
        if lock:
            reasons.append(lock)
    bad = non_finite_metrics({k: v for k, v in values.items() if k not in ("completed", "failure_reason")})
    if bad:
        reasons.append(f"metric {bad[0]} is not a finite number" if len(bad) == 1
                       else f"metrics {', '.join(bad)} are not finite numbers")
    return reasons


def completion(results: Results, values: Mapping[str, Any], oncoming: str | None = None) -> dict[str, Any]:
    """``{"completed": bool, "failure_reason": str or None}`` for metrics ``values`` of ``results``.

    For callers that add metrics after :func:`compute_metrics` (controller step times) or know
    the oncoming element only then: ``metrics.update(completion(results, metrics, "Cl1"))``.
    """
    reasons = failure_reasons(results, values, oncoming)
    return {"completed": not reasons, "failure_reason": "; ".join(reasons) if reasons else None}


# ---------------------------------------------------------------------------------------------
# the summary
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShiftMetrics:
    """Shift-quality summary; NaN marks a metric that could not be computed (missing signal or phase).

    Attributes
    ----------
    torque_phase_s, speed_phase_s : float
        Durations of the ``TORQUE`` and ``SPEED`` phases [s].
    shift_time_s : float
        See :func:`shift_time` [s].
    peak_jerk_mps3, rms_jerk_mps3 : float
        Peak :math:`|j|` and time-RMS of the filtered jerk in the evaluation window [m/s^3].
    vdv_mps175 : float
        Vibration dose value of the Wd-weighted vehicle acceleration [m/s^1.75].
    clutch_energy_J : float
        Sum of the per-element friction energies [J].
    clutch_energy_by_element_J : dict of str to float
    output_torque_dip_pct : float
        See :func:`output_torque_dip` [%]; evaluated from the first ``TORQUE``/``SPEED`` start to
        the end of the last phase (``REINST`` included), the reference taken just before.  A
        percentage of the pre-shift torque: meaningful for power-on shifts; for power-off shifts
        (a small coast torque) use ``output_torque_dip_Nm``.
    output_torque_dip_Nm : float
        See :func:`output_torque_loss` [N m], over the same window: the torque lost in N m, the
        engine braking lost in a power-off shift.
    constraint_violations : int
        See :func:`constraint_violations`.
    solver_failures : int
        Controller solver failures reported by the run.
    peak_clutch_power_W : float
        Largest single-element friction power [W].
    jerk_filter : str
        The jerk filter, e.g. ``"butterworth-2 10 Hz zero-phase"``.
    completed : bool
        False for a failed shift: the oncoming element did not end locked
        (:func:`oncoming_lock_failure`) or a metric is not finite (:func:`non_finite_metrics`).
        The numbers of a failed shift describe the record, not a shift.
    failure_reason : str or None
        Why the shift failed (None when completed), e.g. ``"oncoming element Cl1 never locked
        within 3 s"``.
    """

    torque_phase_s: float
    speed_phase_s: float
    shift_time_s: float
    peak_jerk_mps3: float
    rms_jerk_mps3: float
    vdv_mps175: float
    clutch_energy_J: float  # noqa: N815 (the unit suffix is part of the agreed key)
    clutch_energy_by_element_J: dict[str, float] = field(default_factory=dict)  # noqa: N815
    output_torque_dip_pct: float = math.nan
    output_torque_dip_Nm: float = math.nan  # noqa: N815
    constraint_violations: int = 0
    solver_failures: int = 0
    peak_clutch_power_W: float = math.nan  # noqa: N815
    jerk_filter: str = ""
    completed: bool = True
    failure_reason: str | None = None

    def __post_init__(self) -> None:
        if self.completed and self.failure_reason is not None:
            raise MetricsError(f"a completed shift has no failure reason, found {self.failure_reason!r}")
        if not self.completed and not self.failure_reason:
            raise MetricsError("a failed shift (completed=False) needs a failure_reason saying why")

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict with the field names as keys (JSON-ready apart from NaN)."""
        return {
            "torque_phase_s": self.torque_phase_s,
            "speed_phase_s": self.speed_phase_s,
            "shift_time_s": self.shift_time_s,
            "peak_jerk_mps3": self.peak_jerk_mps3,
            "rms_jerk_mps3": self.rms_jerk_mps3,
            "vdv_mps175": self.vdv_mps175,
            "clutch_energy_J": self.clutch_energy_J,
            "clutch_energy_by_element_J": dict(self.clutch_energy_by_element_J),
            "output_torque_dip_pct": self.output_torque_dip_pct,
            "output_torque_dip_Nm": self.output_torque_dip_Nm,
            "constraint_violations": self.constraint_violations,
            "solver_failures": self.solver_failures,
            "peak_clutch_power_W": self.peak_clutch_power_W,
            "jerk_filter": self.jerk_filter,
            "completed": self.completed,
            "failure_reason": self.failure_reason,
        }


def compute_metrics(
    results: Results,
    *,
    vehicle_acceleration: str | None = "a_vehicle",
    output_torque: str | None = "tau_out",
    clutch_elements: Iterable[str] | None = None,
    jerk_cutoff_hz: float = 10.0,
    jerk_filter_order: int = 2,
    window: tuple[float, float] | None = None,
    bounds: Mapping[str, tuple[float | str | np.ndarray | None, float | str | np.ndarray | None]] | None = None,
    solver_failures: int | None = None,
    torque_reference_window_s: float = 0.1,
    sample_rate_hz: float | None = None,
    vdv_k: float = 1.0,
    oncoming: str | None = None,
    **clutch_lookup: Any,
) -> ShiftMetrics:
    """All shift-quality metrics of one run.

    Parameters
    ----------
    results : Results
    vehicle_acceleration : str or None
        Signal of the longitudinal vehicle acceleration [m/s^2] for jerk and VDV (None: NaN).
    output_torque : str or None
        Signal of the output-shaft torque [N m] for the dip (None: NaN).
    clutch_elements : iterable of str, optional
        Shift elements whose friction energy is summed.  Default: ``metadata["clutch_elements"]``
        (the simulator records the gearbox's); neither is a :class:`MetricsError` (the metrics know
        no gearbox).  With no element (``()``) the energy and power are NaN.
    jerk_cutoff_hz, jerk_filter_order : float, int
        The jerk low-pass (see :func:`jerk`).
    window : (float, float), optional
        Evaluation window [s] (default: the span of all phases, else the whole record).
    bounds : mapping, optional
        Signal bounds for :func:`constraint_violations` (none: 0 violations).
    solver_failures : int, optional
        Default: ``metadata["solver_failures"]``, else 0.
    torque_reference_window_s : float
        Averaging window before the shift for the torque-dip reference [s].
    sample_rate_hz : float, optional
        Resampling rate for non-uniform records (jerk and VDV).
    vdv_k : float
        Axis multiplying factor of the VDV (1.4 for the ISO 2631-1 x-axis health assessment).
    oncoming : str, optional
        The element the shift must lock (default ``metadata["oncoming"]``); the shift is failed
        (``completed`` False) when it does not end locked (:func:`oncoming_lock_failure`).
        Without one only the finiteness of the metrics decides.
    **clutch_lookup
        ``power_templates``, ``pair_templates`` for :func:`clutch_power`.

    Raises
    ------
    UnknownSignalError
        A named signal (acceleration, torque, a bounded signal, an explicitly listed element's
        power) is missing; the message names it.
    """
    phases = results.phases
    if window is None:
        window = _all_phases_window(phases)

    peak_j = rms_j = v = math.nan
    if vehicle_acceleration is not None:
        acc = results[vehicle_acceleration]
        tj, j = jerk(
            results.time, acc, cutoff_hz=jerk_cutoff_hz, order=jerk_filter_order, sample_rate_hz=sample_rate_hz
        )
        peak_j = peak_abs(tj, j, window)
        rms_j = rms(tj, j, window)
        v = vdv(results.time, acc, window=window, sample_rate_hz=sample_rate_hz, k=vdv_k)

    dip = dip_nm = math.nan
    core = shift_window(phases)
    if output_torque is not None:
        torque = results[output_torque]
        if core is not None:
            dip_end = max(core[1], max(p.end for p in phases))
            dip = output_torque_dip(
                results.time, torque, core[0], dip_end, reference_window_s=torque_reference_window_s
            )
            dip_nm = output_torque_loss(
                results.time, torque, core[0], dip_end, reference_window_s=torque_reference_window_s
            )

    elements = _resolve_elements(results, clutch_elements, clutch_lookup)
    by_element = clutch_energy(results, elements, window=window, **clutch_lookup)
    total = float(sum(by_element.values())) if by_element else math.nan
    peak_p = peak_clutch_power(results, elements, window=window, **clutch_lookup)

    violations = constraint_violations(results, bounds, window=window) if bounds else 0
    if solver_failures is None:
        solver_failures = int(results.metadata.get("solver_failures", 0) or 0)

    values = dict(
        torque_phase_s=phase_duration(phases, "TORQUE"),
        speed_phase_s=phase_duration(phases, "SPEED"),
        shift_time_s=shift_time(phases),
        peak_jerk_mps3=peak_j,
        rms_jerk_mps3=rms_j,
        vdv_mps175=v,
        clutch_energy_J=total,
        clutch_energy_by_element_J=by_element,
        output_torque_dip_pct=dip,
        output_torque_dip_Nm=dip_nm,
        constraint_violations=violations,
        solver_failures=int(solver_failures),
        peak_clutch_power_W=peak_p,
        jerk_filter=jerk_filter_label(jerk_cutoff_hz, jerk_filter_order),
    )
    if oncoming is None:
        oncoming = results.metadata.get("oncoming")
    return ShiftMetrics(**values, **completion(results, values, oncoming))
