r"""The hydraulic actuator's time constant: identified from a shift, compensated in the next.

A TCU's controllers are tuned on a nominal pressure response (the filled actuator's first-order
lag :math:`\tau_0` behind a dead time :math:`T_d`, :mod:`gearbox_models.actuator`).  A slower
valve or a stiffer-than-nominal oil (cold, aged) doubles :math:`\tau`; nothing in the friction
or torque estimates sees it, but the oncoming capacity then trails its planned ramp in the torque
phase, the offgoing clutch lets go late and the shift's heat and jerk grow.

**Identification** (:func:`identify_time_constant`).  The TCU knows the requests :math:`u_k` it
sent and measures the clutch capacity :math:`C_k` (the pressure signal times :math:`k_T`: the
same ``cap(<element>)`` signal the estimator and the kiss-point detection use).  While the
actuator is filled, unsaturated and off its rate limit,

.. math::

    C_{k+1} = a\,C_k + (1 - a)\,u_{k-d},\qquad a = e^{-\Delta t/\tau},\qquad
    d = \operatorname{round}(T_d/\Delta t),

so with :math:`e_k = C_k - u_{k-d}`, :math:`e_{k+1} = a\,e_k`: least squares over the shift's
rows gives :math:`\hat a = \sum e_{k+1} e_k / \sum e_k^2`, its standard deviation
:math:`\sigma_a = s/\sqrt{\sum e_k^2}` (:math:`s` the residuals' RMS), and
:math:`\hat\tau = -\Delta t/\ln\hat a`, :math:`\sigma_\tau = \Delta t\,\sigma_a/(\hat a \ln^2\hat a)`.

**Compensation** (:class:`LagCompensator`, :class:`LagCompensatingController`).  The controller
keeps its nominal actuator (its MPC prediction model, feedforward lead, preview and trajectory
lead are tuned for :math:`\tau_0`); the request it makes, :math:`r`, gets the lead that makes the
actuator of time constant :math:`\hat\tau` follow the *slow* part of :math:`r` as the nominal
one would.  Model matching of the whole request, :math:`u = \frac{1 + \hat\tau s}{1 + \tau_0 s}\,r`,
would also amplify its fast part (the speed-sensor noise a PID passes on) by
:math:`\hat\tau/\tau_0`; the lead is therefore taken from :math:`r_s = r/(1 + \tau_0 s)`, what the
nominal actuator passes, and added to :math:`r`:

.. math::

    u = r + \Big(\frac{1 + \hat\tau s}{1 + \tau_0 s} - 1\Big) r_s
      = r + \frac{(\hat\tau - \tau_0)\,s}{(1 + \tau_0 s)^2}\, r,

whose response through the slow actuator is the nominal one to first order in :math:`s`
(:math:`1 - \tau_0 s`) and whose high-frequency gain is 1.  Per sample, exactly for the matching
part, with :math:`a_0 = e^{-\Delta t/\tau_0}` and :math:`\hat a = e^{-\Delta t/\hat\tau}`:

.. math::

    r_{s,k} = a_0\,r_{s,k-1} + (1 - a_0)\,r_k,\qquad
    m_{k+1} = a_0\,m_k + (1 - a_0)\,r_{s,k},\qquad
    v_k = \frac{m_{k+1} - \hat a\,M_k}{1 - \hat a},\qquad M_{k+1} = \hat a\,M_k + (1 - \hat a)\,v_k,

    u_k = \operatorname{clip}\big(r_k + v_k - r_{s,k},\; \min(r_k, u_{floor}),\; u_{max}\big),

(:math:`m` the nominal actuator's response to :math:`r_s`, :math:`M` the slow one's to :math:`v`,
equal to :math:`m`).  A positive request stays positive (at least :math:`\min(r_k, u_{floor})`): a
zero request releases the clutch, whose chamber then drains and must fill again, so a faster fall
towards a lower level must not pass through zero; a zero request is sent as zero.  The dead time
is the same on both sides and drops out.  With :math:`\hat\tau = \tau_0` the compensator passes
:math:`r` through unchanged.

Measured (experiment 5, actuator lag x2, 2 rpm noise, 5th adapted shift, peak jerk over nominal):
3 -> 4 POUS MIMO MPC 1.16 with the whole request matched, 0.90 with the lead from :math:`r_s`;
PID 1.11 / 1.07; 3 -> 2 PFDS PID 1.18 / 1.26.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ShiftControlError, check_finite

__all__ = [
    "LagCompensatingController",
    "LagCompensator",
    "TimeConstantEstimate",
    "identify_time_constant",
]


@dataclass(frozen=True)
class TimeConstantEstimate:
    """A time constant identified from one shift (:func:`identify_time_constant`).

    Attributes
    ----------
    time_constant_s
        :math:`\\hat\\tau` [s] (NaN when the shift had too few usable rows or no decay).
    std_s
        Its standard deviation [s] (inf when not identified).
    rows
        Number of rows used.
    """

    time_constant_s: float
    std_s: float
    rows: int

    @property
    def identified(self) -> bool:
        """Whether the shift gave an estimate."""
        return math.isfinite(self.time_constant_s) and math.isfinite(self.std_s)


def identify_time_constant(requests, capacities, dt: float, dead_time: float, *, kiss_threshold: float = 1.0,
                           max_capacity: float = math.inf, max_step: float = math.inf, min_error: float = 5.0,
                           min_rows: int = 5) -> TimeConstantEstimate:
    """Least-squares :math:`\\hat\\tau` [s] of the filled actuator from one shift's samples (module docstring).

    Parameters
    ----------
    requests, capacities
        :math:`u_k` sent at sample :math:`k` and :math:`C_k` measured at it [N m], equal length,
        one per controller sample ``dt``.
    dt
        Sample time [s] (> 0).
    dead_time
        :math:`T_d` [s] (>= 0), assumed known (the TCU cycle and the valve's dead time).
    kiss_threshold
        Rows only while :math:`C_k` and :math:`C_{k+1}` are above this [N m] (the chamber filled).
    max_capacity
        Rows only below it [N m] (saturation).
    max_step
        Rows only where :math:`|C_{k+1} - C_k|` is below 95 % of it [N m] (the rate limit's
        :math:`k_T \\dot p_{max} \\Delta t`).
    min_error
        Rows only where :math:`|e_k|` is at least this [N m] (a settled actuator says nothing of :math:`\\tau`).
    min_rows
        Fewer usable rows give no estimate.

    Raises
    ------
    ShiftControlError
        For arrays of different lengths or non-finite values, or a bad ``dt`` / ``dead_time``.
    """
    dt = check_finite("dt", dt, positive=True)
    d = round(check_finite("dead_time", dead_time, non_negative=True) / dt)
    u, c = np.asarray(requests, dtype=float), np.asarray(capacities, dtype=float)
    if u.shape != c.shape or u.ndim != 1:
        raise ShiftControlError(f"requests and capacities must be 1-D arrays of one length, found shapes "
                                f"{u.shape} and {c.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(c))):
        raise ShiftControlError("requests and capacities must be finite; a non-finite sample was found")
    k = np.arange(d, len(c) - 1)
    if len(k) == 0:
        return TimeConstantEstimate(math.nan, math.inf, 0)
    e0, e1 = c[k] - u[k - d], c[k + 1] - u[k - d]
    use = ((c[k] > kiss_threshold) & (c[k + 1] > kiss_threshold) & (c[k] < max_capacity)
           & (c[k + 1] < max_capacity) & (u[k - d] > 0.0) & (np.abs(c[k + 1] - c[k]) < 0.95 * max_step)
           & (np.abs(e0) >= min_error))
    n = int(np.count_nonzero(use))
    if n < min_rows:
        return TimeConstantEstimate(math.nan, math.inf, n)
    e0, e1 = e0[use], e1[use]
    s00 = float(e0 @ e0)
    a = float(e0 @ e1) / s00
    if not 0.0 < a < 1.0:
        return TimeConstantEstimate(math.nan, math.inf, n)
    resid = e1 - a * e0
    std_a = math.sqrt(float(resid @ resid) / max(n - 1, 1) / s00)
    la = math.log(a)
    return TimeConstantEstimate(-dt / la, dt * std_a / (a * la * la), n)


class LagCompensator:
    """A lead on one element's requests: the :math:`\\hat\\tau` actuator follows their slow part as :math:`\\tau_0`'s.

    Parameters
    ----------
    dt
        Sample time [s].
    model_time_constant
        :math:`\\tau_0` [s], the time constant the controller is tuned for.
    time_constant
        :math:`\\hat\\tau` [s], the actuator's (learnt).
    limit
        Largest request [N m] (the element's capacity limit).
    floor
        :math:`u_{floor}` [N m] (> 0): the least request sent for a positive one (keeps the chamber filled).
    """

    def __init__(self, dt: float, model_time_constant: float, time_constant: float, limit: float = math.inf,
                 floor: float = 1.0):
        dt = check_finite("dt", dt, positive=True)
        self.a0 = math.exp(-dt / check_finite("model_time_constant", model_time_constant, positive=True))
        self.a = math.exp(-dt / check_finite("time_constant", time_constant, positive=True))
        if not (isinstance(limit, (int, float)) and limit > 0):
            raise ShiftControlError(f"limit must be a positive number [N m], found {limit!r}")
        self.limit = float(limit)
        self.floor = check_finite("floor", floor, positive=True)
        self._rs: float | None = None
        self._m = self._M = 0.0

    def __call__(self, request: float) -> float:
        """The request to send for the controller's ``request`` [N m] (one call per sample)."""
        r = float(request)
        if not math.isfinite(r):
            raise ShiftControlError(f"request must be a finite number [N m], found {request!r}")
        if self._rs is None:  # the steady state of the first request
            self._rs = self._m = self._M = r
        self._rs = self.a0 * self._rs + (1.0 - self.a0) * r
        self._m = self.a0 * self._m + (1.0 - self.a0) * self._rs
        v = (self._m - self.a * self._M) / (1.0 - self.a)
        self._M = self.a * self._M + (1.0 - self.a) * v
        if r <= 0.0:
            return 0.0  # a release stays a release
        return min(max(r + v - self._rs, min(r, self.floor)), self.limit)


class LagCompensatingController:
    """Around a shift controller: its clutch requests compensated for :math:`\\hat\\tau`, the oncoming's recorded.

    ``controller(meas)`` is called unchanged; the capacities of ``elements`` in its command pass
    through a :class:`LagCompensator` each, and the oncoming element's request as sent and its
    measured capacity ``cap(<oncoming>)`` are recorded for :meth:`identify`.  Other attributes
    are the wrapped controller's.

    Parameters
    ----------
    controller
        A callable ``controller(meas) -> Command`` (e.g. an
        :class:`~shift_control.estimation.EstimatingController`).
    oncoming
        Full name of the oncoming element (recorded, compensated).
    elements
        Full names of the elements compensated (the oncoming and the offgoing).
    dt, model_time_constant, time_constant
        As :class:`LagCompensator`; ``time_constant`` None or equal to the model's: no compensation.
    limits
        Element -> largest request [N m].
    """

    def __init__(self, controller, oncoming: str, elements: tuple[str, ...], *, dt: float,
                 model_time_constant: float, time_constant: float | None = None,
                 limits: dict[str, float] | None = None):
        if not callable(controller):
            raise ShiftControlError(f"controller must be callable, found {type(controller).__name__}")
        if oncoming not in elements:
            raise ShiftControlError(f"oncoming {oncoming!r} must be one of the compensated elements {elements!r}")
        self.inner, self.oncoming, self.dt = controller, oncoming, check_finite("dt", dt, positive=True)
        self.model_time_constant = check_finite("model_time_constant", model_time_constant, positive=True)
        tau = self.model_time_constant if time_constant is None else check_finite("time_constant", time_constant,
                                                                                  positive=True)
        self.time_constant = tau
        limits = dict(limits or {})
        self.compensators = {e: LagCompensator(self.dt, self.model_time_constant, tau, limits.get(e, math.inf))
                             for e in elements} if tau != self.model_time_constant else {}
        self.sent: list[float] = []
        self.measured: list[float] = []

    def __call__(self, meas):
        """One sample: the controller's command with the compensated requests; the oncoming's sample recorded."""
        from simulator import Command

        cmd = self.inner(meas)
        cap = dict(cmd.capacity)
        for e, comp in self.compensators.items():
            cap[e] = comp(cap.get(e, 0.0))
        self.sent.append(float(cap.get(self.oncoming, 0.0)))
        self.measured.append(float(meas.signals[f"cap({self.oncoming})"]))
        return Command(cmd.inputs, cap)

    def __getattr__(self, name: str):
        if name == "inner":  # not yet set (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def identify(self, dead_time: float, **limits) -> TimeConstantEstimate:
        """:func:`identify_time_constant` on the recorded samples (``limits``: its keyword arguments)."""
        return identify_time_constant(self.sent, self.measured, self.dt, dead_time, **limits)
