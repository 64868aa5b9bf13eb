"""Hydraulic clutch actuator: from the controller's torque request to the clutch capacity.

Signal chain of one shift element (all per :meth:`HydraulicActuator.step`, fixed or varying
step ``dt``):

1. **Request** :math:`T_{req}` [N m], clipped to :math:`[0, T_{max}]` (negative requests
   mean "open"; NaN is an error).  A request at or below :data:`RELEASE_REQUEST` (1 uN m)
   is a release: a controller's zero arrives as floating-point round-off (1e-16 .. 1e-9
   N m from a QP at its bound), and that must not decide between holding the chamber at
   the kiss pressure (any positive request) and draining it (zero).
2. **Dead time** :math:`T_d` (valve and TCU cycle): a delay line of the requests, read by
   linear interpolation between stored samples (exact when ``dt`` divides :math:`T_d`).
3. **Fill** to the kiss point: the first non-zero (delayed) request starts filling the
   piston chamber, which takes :math:`t_{fill}`; until it is full the capacity is zero.
   A released clutch (zero request) first loses its pressure; once it is at the kiss
   pressure it drains (:math:`t_{drain}` for a full drain) and must fill again (a partly
   drained chamber refills in proportion).
4. **Pressure**: once filled, a first-order lag :math:`\\tau\\dot p = p_{ref} - p`,
   discretised exactly for a request held over the step,
   :math:`p^+ = p_{ref} + (p - p_{ref})\\,e^{-\\Delta t/\\tau}`, followed by the rate limit
   :math:`|p^+ - p| \\le \\dot p_{max}\\,\\Delta t`.  The target is
   :math:`p_{ref} = p_{kiss} + T_{req}/k_T` while a torque is requested, 0 once released.
5. **Capacity** :math:`T = k_T \\max(p - p_{kiss}, 0)`, saturated to :math:`[0, T_{max}]`,
   with :math:`k_T = N_f A \\mu_d r_e` [N m/Pa] from the :class:`ClutchPack`.

:math:`T_{max}` is :attr:`ClutchPack.max_dynamic_torque` (:math:`k_T p_{max}`, about
740 N m): ``p_max`` of the pack is read as the maximum *clamping* pressure, net of the kiss
(return-spring) pressure, so the actuator's full capacity is the one the friction laws'
command ``com`` is normalised with; the line pressure then reaches :math:`p_{kiss} + p_{max}`.

For MPC, :meth:`HydraulicActuator.linear_model` gives the filled, unsaturated,
rate-limit-free part as a discrete first-order lag plus an integer delay on the capacity.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from .parameters import ClutchPack

__all__ = [
    "DEFAULT_ACTUATOR",
    "RELEASE_REQUEST",
    "ActuatorError",
    "ActuatorInputError",
    "ActuatorParameterError",
    "ActuatorParameters",
    "HydraulicActuator",
    "LinearActuatorModel",
    "pressure_from_torque",
    "torque_from_pressure",
    "torque_per_pascal",
]

_TIME_EPS = 1e-9
"""Tolerance [s] on time comparisons (delay-line sample times, fill completion)."""

RELEASE_REQUEST = 1e-6
"""Largest request [N m] read as a release (zero).  A million times the round-off a controller's
zero carries (a QP's solution at its lower bound: 1e-15 N m seen) and a million times below the
smallest intended hold request (a fill request of 2 N m and up), so that the choice between
holding at the kiss pressure and draining never hangs on the last bits of a float."""


class ActuatorError(ValueError):
    """Base of the actuator errors; ``parameter`` names the offending parameter or input."""

    def __init__(self, parameter: str, message: str):
        self.parameter = parameter
        super().__init__(f"hydraulic actuator, {parameter}: {message}")


class ActuatorParameterError(ActuatorError):
    """An :class:`ActuatorParameters` field is not a finite positive number."""


class ActuatorInputError(ActuatorError):
    """A call argument (``dt``, ``request_torque``) is invalid."""


@dataclass(frozen=True)
class ActuatorParameters:
    """Parameters of the hydraulic actuator of one clutch; all [E] estimates.

    Attributes
    ----------
    fill_time
        :math:`t_{fill}` [s], empty chamber to kiss point: 0.12 s. [E] fill phases of
        automatic-transmission clutches last about 0.1-0.2 s.
    kiss_pressure
        :math:`p_{kiss}` [Pa], pressure balancing the return spring: 0.2 MPa. [E] a
        return-spring preload of 1.6 kN on the 8e-3 m^2 piston.
    time_constant
        :math:`\\tau` [s] of the pressure lag: 30 ms. [E] proportional solenoid valve plus
        line and piston-chamber compliance.
    dead_time
        :math:`T_d` [s]: 10 ms. [E] one TCU cycle plus valve response.
    rate_limit
        :math:`\\dot p_{max}` [Pa/s]: 20 MPa/s. [E] valve flow limit; from kiss to full
        pressure (1.6 MPa) in 80 ms.
    drain_time
        :math:`t_{drain}` [s], kiss point to empty once released: 0.10 s. [E] the return
        spring empties the chamber a little faster than the valve fills it.
    """

    fill_time: float = 0.12
    kiss_pressure: float = 0.2e6
    time_constant: float = 0.030
    dead_time: float = 0.010
    rate_limit: float = 20e6
    drain_time: float = 0.10

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise ActuatorParameterError(f.name, f"must be a number, found {value!r}") from None
            if not (math.isfinite(x) and x > 0.0):
                raise ActuatorParameterError(f.name, f"must be a finite positive number, found {value!r}")
            object.__setattr__(self, f.name, x)


DEFAULT_ACTUATOR = ActuatorParameters()
"""The default actuator parameters."""


class LinearActuatorModel(NamedTuple):
    """Discrete model :math:`T_{k+1} = a\\,T_k + b\\,T_{req,k-d}` of a filled actuator.

    Attributes
    ----------
    a
        :math:`e^{-\\Delta t/\\tau}` [-].
    b
        :math:`1 - a` [-] (unit static gain, capacity in N m follows the request in N m).
    delay_steps
        :math:`d`, the dead time (plus the fill time if asked for) in steps.
    """

    a: float
    b: float
    delay_steps: int


# ----------------------------------------------------------------------------- conversions


def torque_per_pascal(clutch: ClutchPack) -> float:
    """:math:`k_T = N_f A \\mu_d r_e` [N m/Pa], capacity per pascal above the kiss pressure."""
    return clutch.faces * clutch.piston_area * clutch.mu_dynamic * clutch.r_effective


def torque_from_pressure(pressure, clutch: ClutchPack, kiss_pressure: float = DEFAULT_ACTUATOR.kiss_pressure):
    """Dynamic capacity :math:`k_T \\max(p - p_{kiss}, 0)` [N m] at pressure ``pressure`` [Pa].

    Not saturated at :math:`T_{max}`; numbers or arrays.
    """
    return torque_per_pascal(clutch) * np.maximum(np.asarray(pressure, dtype=float) - kiss_pressure, 0.0)[()]


def pressure_from_torque(torque, clutch: ClutchPack, kiss_pressure: float = DEFAULT_ACTUATOR.kiss_pressure):
    """Pressure [Pa] giving capacity ``torque`` [N m]: :math:`p_{kiss} + T/k_T` (torque clipped at 0)."""
    return kiss_pressure + np.maximum(np.asarray(torque, dtype=float), 0.0)[()] / torque_per_pascal(clutch)


# ----------------------------------------------------------------------------- actuator


def _check_dt(dt) -> float:
    try:
        x = float(dt)
    except (TypeError, ValueError):
        raise ActuatorInputError("dt", f"must be a number of seconds, found {dt!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ActuatorInputError("dt", f"must be a finite positive step [s], found {dt!r}")
    return x


class HydraulicActuator:
    """Numeric state of the hydraulic actuator of one clutch (fill, dead time, lag, limits).

    Parameters
    ----------
    clutch
        The clutch pack (default :class:`ClutchPack`), for the torque/pressure conversion
        and the maximum capacity.
    parameters
        Hydraulic parameters (default :data:`DEFAULT_ACTUATOR`).
    request_torque
        Initial steady state, as for :meth:`reset` (default 0: empty, released).

    Notes
    -----
    State: time, the delay line of requests, the remaining fill time and the pressure
    (diagnostic only while not filled: :math:`p_{kiss}` times the filled fraction).
    Invariant: a filled actuator has :math:`p \\ge p_{kiss}`.
    """

    def __init__(
        self,
        clutch: ClutchPack | None = None,
        parameters: ActuatorParameters = DEFAULT_ACTUATOR,
        request_torque: float = 0.0,
    ):
        if not isinstance(parameters, ActuatorParameters):
            raise ActuatorParameterError("parameters", f"must be ActuatorParameters, found {type(parameters).__name__}")
        self.clutch = clutch or ClutchPack()
        self.parameters = parameters
        self.k_torque = torque_per_pascal(self.clutch)
        """:math:`k_T` [N m/Pa]."""
        self.max_capacity = float(self.clutch.max_dynamic_torque)
        """:math:`T_{max}` [N m]."""
        self.reset(request_torque)

    # -- state ---------------------------------------------------------------------------

    def reset(self, request_torque: float = 0.0) -> None:
        """Restart at time 0 in the steady state of a constant request [N m].

        0 (default) is the released, drained actuator; a positive request gives a filled
        chamber at the corresponding pressure (e.g. a clutch holding a gear at the start).
        """
        u = self._clip_request(request_torque)
        self.time = 0.0
        self._history: deque[tuple[float, float]] = deque([(-math.inf, u)])
        if u > 0.0:
            self._fill_remaining = 0.0
            self.pressure = self._target_pressure(u)
        else:
            self._fill_remaining = self.parameters.fill_time
            self.pressure = 0.0

    @property
    def is_filled(self) -> bool:
        """Whether the chamber is at the kiss point (capacity can build up)."""
        return self._fill_remaining <= 0.0

    @property
    def fill_fraction(self) -> float:
        """Filled fraction of the chamber [-], 1 at the kiss point."""
        return 1.0 - self._fill_remaining / self.parameters.fill_time

    @property
    def capacity(self) -> float:
        """Current capacity torque [N m], :math:`\\mathrm{clip}(k_T(p - p_{kiss}), 0, T_{max})`."""
        if not self.is_filled:
            return 0.0
        raw = self.k_torque * (self.pressure - self.parameters.kiss_pressure)
        return min(max(raw, 0.0), self.max_capacity)

    # -- stepping ------------------------------------------------------------------------

    def step(self, request_torque: float, dt: float) -> float:
        """Advance by exactly ``dt`` [s] with ``request_torque`` [N m] held over the step.

        Parameters
        ----------
        request_torque
            Requested capacity [N m]; clipped to :math:`[0, T_{max}]`, NaN is an error.
        dt
            Step [s], > 0 (intended 1e-3 .. 1e-2 s; it may vary between calls).

        Returns
        -------
        float
            The capacity torque [N m] at the end of the step.

        Raises
        ------
        ActuatorInputError
            ``dt`` not a finite positive number, or ``request_torque`` NaN / not a number.
        """
        dt = _check_dt(dt)
        u_now = self._clip_request(request_torque)
        self._history.append((self.time, u_now))
        u = self._delayed(self.time - self.parameters.dead_time)
        if u > 0.0:
            self._apply(u, dt)
        else:
            self._release(dt)
        self.time += dt
        self._forget(self.time - self.parameters.dead_time)
        return self.capacity

    def _apply(self, u: float, dt: float) -> None:
        p = self.parameters
        if not self.is_filled:
            if self._fill_remaining > dt + _TIME_EPS:
                self._fill_remaining -= dt
                self.pressure = p.kiss_pressure * self.fill_fraction
                return
            dt -= self._fill_remaining  # the rest of the step builds pressure
            self._fill_remaining = 0.0
            self.pressure = p.kiss_pressure
            if dt <= _TIME_EPS:
                return
        self.pressure = self._lag(self.pressure, self._target_pressure(u), dt)

    def _release(self, dt: float) -> None:
        p = self.parameters
        if self.is_filled and self.pressure > p.kiss_pressure:
            lagged = self._lag(self.pressure, 0.0, dt)
            if lagged > p.kiss_pressure:
                self.pressure = lagged
                return
            dt -= self._time_to_kiss(dt)  # the rest of the step drains the chamber
            self.pressure = p.kiss_pressure
        self._drain(dt)

    def _time_to_kiss(self, dt: float) -> float:
        """Time [s] within a step of length ``dt`` for a released pressure to fall to :math:`p_{kiss}`.

        Exact for the lag (:math:`\\tau \\ln(p/p_{kiss})`) or, if the step is rate
        limited, for the ramp (:math:`(p - p_{kiss})/\\dot p_{max}`).
        """
        p = self.parameters
        p0 = self.pressure
        if p0 * (1.0 - math.exp(-dt / p.time_constant)) > p.rate_limit * dt:
            s = (p0 - p.kiss_pressure) / p.rate_limit
        else:
            s = p.time_constant * math.log(p0 / p.kiss_pressure)
        return min(max(s, 0.0), dt)

    def _drain(self, dt: float) -> None:
        p = self.parameters
        if dt > _TIME_EPS:
            self._fill_remaining = min(self._fill_remaining + dt * p.fill_time / p.drain_time, p.fill_time)
        self.pressure = p.kiss_pressure * self.fill_fraction

    def _lag(self, pressure: float, target: float, dt: float) -> float:
        p = self.parameters
        lagged = target + (pressure - target) * math.exp(-dt / p.time_constant)
        limit = p.rate_limit * dt
        return pressure + min(max(lagged - pressure, -limit), limit)

    def _target_pressure(self, u: float) -> float:
        return self.parameters.kiss_pressure + u / self.k_torque

    def _clip_request(self, request_torque) -> float:
        try:
            u = float(request_torque)
        except (TypeError, ValueError):
            raise ActuatorInputError("request_torque", f"must be a number [N m], found {request_torque!r}") from None
        if math.isnan(u):
            raise ActuatorInputError("request_torque", "is NaN")
        if u <= RELEASE_REQUEST:
            return 0.0
        return min(u, self.max_capacity)

    # -- delay line ----------------------------------------------------------------------

    def _delayed(self, t: float) -> float:
        """Request at time ``t``: linear interpolation between the stored samples."""
        hist = self._history
        k = len(hist) - 1
        while k > 0 and hist[k][0] > t + _TIME_EPS:
            k -= 1
        t_k, u_k = hist[k]
        if k == len(hist) - 1 or t - t_k <= _TIME_EPS or t_k == -math.inf:  # -inf: the reset state
            return u_k
        t_next, u_next = hist[k + 1]
        return u_k + (t - t_k) / (t_next - t_k) * (u_next - u_k)

    def _forget(self, t: float) -> None:
        """Drop samples no later read (keep the last one at or before ``t``)."""
        hist = self._history
        while len(hist) > 1 and hist[1][0] <= t + _TIME_EPS:
            hist.popleft()

    # -- models --------------------------------------------------------------------------

    def linear_model(self, dt: float, *, include_fill: bool = False) -> LinearActuatorModel:
        """Discrete first-order lag plus dead time of the capacity, for MPC prediction.

        :math:`T_{k+1} = a T_k + b\\,T_{req,k-d}`, :math:`a = e^{-\\Delta t/\\tau}`,
        :math:`b = 1 - a`, :math:`d = \\mathrm{round}(T_d/\\Delta t)`.  It is exact for
        :meth:`step` when the actuator is filled, the request stays in
        :math:`(0, T_{max}]`, the rate limit is inactive (:attr:`linear_step_limit`) and
        ``dt`` divides :math:`T_d`.  With ``include_fill`` the delay also covers the fill
        time, :math:`d = \\mathrm{round}((T_d + t_{fill})/\\Delta t)`: the first engagement
        of an empty clutch from rest.
        """
        dt = _check_dt(dt)
        p = self.parameters
        delay = p.dead_time + (p.fill_time if include_fill else 0.0)
        a = math.exp(-dt / p.time_constant)
        return LinearActuatorModel(a, 1.0 - a, round(delay / dt))

    @property
    def linear_step_limit(self) -> float:
        """Largest request step [N m] for which the rate limit stays inactive, :math:`k_T \\dot p_{max} \\tau`.

        The lag's fastest rate is :math:`\\Delta p/\\tau` right after a step, so steps of the
        request up to this size (about 280 N m by default) keep :meth:`step` linear.
        """
        p = self.parameters
        return self.k_torque * p.rate_limit * p.time_constant
