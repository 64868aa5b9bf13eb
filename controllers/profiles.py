"""Reference profiles for the speed phase.

:class:`SpeedProfile` is the minimum-jerk (quintic) transition of a speed from
:math:`\\omega_0` to :math:`\\omega_1` in :math:`T` seconds, starting at :math:`t_0`:

.. math::

    \\tau = \\frac{t - t_0}{T} \\in [0, 1], \\qquad
    s(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5, \\qquad
    \\omega(t) = \\omega_0 + (\\omega_1 - \\omega_0)\\,s(\\tau),

with :math:`s(0) = 0`, :math:`s(1) = 1` and zero first and second derivatives at both
ends: the input shaft leaves the old gear's speed and arrives at the new gear's without a
step in acceleration, so the inertia torque (and the output torque) has no step either.
Before :math:`t_0` the profile holds :math:`\\omega_0`, after :math:`t_0 + T` it holds
:math:`\\omega_1`.  Peak rate :math:`\\tfrac{15}{8}\\,\\Delta\\omega/T` at :math:`\\tau = 1/2`,
peak acceleration :math:`\\tfrac{10}{\\sqrt 3}\\,\\Delta\\omega/T^2` at
:math:`\\tau = \\tfrac12 \\mp \\tfrac{\\sqrt 3}{6}`.

The speed can be the input-shaft speed [rad/s] or a slip speed (the PID of
:mod:`controllers.pid` tracks the oncoming element's slip from its value at the start of
the speed phase to zero).

**Front-loaded profiles.**  With ``exponent`` :math:`p \\ge 2` the shape is

.. math::

    s_p(\tau) = 1 - (1 - \tau)^p\\,(1 + p\tau), \\qquad
    s_p'(\tau) = p(p + 1)\\,\tau\\,(1 - \tau)^{p-1}

(:func:`front_loaded`; :math:`p = 2` is the cubic smoothstep).  It starts with zero rate
like the quintic but reaches its peak rate early (at :math:`\tau = 1/p`) and lands with
every derivative up to order :math:`p - 1` zero.  The part of the change still to come,
integrated, :math:`\\int_0^1 (1 - s_p)\\,d\tau = 2/(p + 2)`, is the slip-time integral a
slipping clutch dissipates over: 1/2 for the quintic, 1/3 for :math:`p = 4`, i.e. a third
less heat at the same clutch torque and duration, for a peak rate of
:math:`(p + 1)(1 - 1/p)^{p-1}\\,\\Delta\\omega/T` (2.11 for :math:`p = 4`, the quintic 1.875).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ProfileError", "SpeedProfile", "front_loaded", "minimum_jerk"]


class ProfileError(ValueError):
    """A profile with a bad parameter (non-positive duration, non-finite speed, bad sampling)."""


def minimum_jerk(tau, order: int = 0):
    """The normalised quintic :math:`s(\\tau)` or its ``order``-th derivative in :math:`\\tau`.

    ``tau`` is clipped to [0, 1]; derivatives are zero outside (0, 1).  Numbers or arrays.
    """
    t = np.asarray(tau, dtype=float)
    inside = (t > 0.0) & (t < 1.0)
    c = np.clip(t, 0.0, 1.0)
    if order == 0:
        out = c**3 * (10.0 - 15.0 * c + 6.0 * c**2)
    elif order == 1:
        out = np.where(inside, 30.0 * c**2 * (1.0 - c) ** 2, 0.0)
    elif order == 2:
        out = np.where(inside, 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c), 0.0)
    elif order == 3:
        out = np.where(inside, 60.0 - 360.0 * c + 360.0 * c**2, 0.0)
    else:
        raise ProfileError(f"derivative order must be 0, 1, 2 or 3, found {order!r}")
    return out[()] if out.ndim == 0 else out


def front_loaded(tau, p: float, order: int = 0):
    """The front-loaded shape :math:`s_p(\\tau) = 1 - (1-\\tau)^p (1 + p\\tau)` or its ``order``-th derivative.

    ``tau`` is clipped to [0, 1]; derivatives are zero outside (0, 1); ``p >= 2`` (module docstring).

    .. math::

        s_p' = p(p+1)\\,\\tau(1-\\tau)^{p-1}, \\quad
        s_p'' = p(p+1)(1-\\tau)^{p-2}(1 - p\\tau), \\quad
        s_p''' = -p(p+1)(p-1)(1-\\tau)^{p-3}(2 - p\\tau).
    """
    if isinstance(p, bool) or not isinstance(p, (int, float, np.integer, np.floating)) or not p >= 2:
        raise ProfileError(f"front-loaded profile exponent must be a number >= 2, found {p!r}")
    t = np.asarray(tau, dtype=float)
    inside = (t > 0.0) & (t < 1.0)
    c = np.clip(t, 0.0, 1.0)
    u = 1.0 - c
    k = p * (p + 1.0)
    if order == 0:
        out = 1.0 - u**p * (1.0 + p * c)
    elif order == 1:
        out = np.where(inside, k * c * u ** (p - 1.0), 0.0)
    elif order == 2:
        out = np.where(inside, k * u ** (p - 2.0) * (1.0 - p * c), 0.0)
    elif order == 3:
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(inside, -k * (p - 1.0) * u ** (p - 3.0) * (2.0 - p * c), 0.0)
    else:
        raise ProfileError(f"derivative order must be 0, 1, 2 or 3, found {order!r}")
    return out[()] if out.ndim == 0 else out


@dataclass(frozen=True)
class SpeedProfile:
    """Minimum-jerk speed transition (see the module docstring).

    Attributes
    ----------
    w_start, w_end
        Speeds at the start and the end [rad/s].
    duration
        :math:`T` [s], positive.
    t_start
        :math:`t_0` [s].
    exponent
        None for the minimum-jerk quintic; a number :math:`p \\ge 2` for the front-loaded
        shape of :func:`front_loaded` (module docstring).
    """

    w_start: float
    w_end: float
    duration: float
    t_start: float = 0.0
    exponent: float | None = None

    def __post_init__(self):
        for name in ("w_start", "w_end", "duration", "t_start"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ProfileError(f"speed profile {name} must be a finite number, found {v!r}")
            object.__setattr__(self, name, float(v))
        if self.duration <= 0:
            raise ProfileError(f"speed profile duration must be positive [s], found {self.duration}")
        if self.exponent is not None:
            front_loaded(0.5, self.exponent)  # raises for a bad exponent
            object.__setattr__(self, "exponent", float(self.exponent))

    def shape(self, tau, order: int = 0):
        """The normalised shape (or its ``order``-th derivative in :math:`\\tau`) of this profile."""
        if self.exponent is None:
            return minimum_jerk(tau, order)
        return front_loaded(tau, self.exponent, order)

    @property
    def slip_integral(self) -> float:
        """:math:`\\int_0^1 (1 - s(\\tau))\\,d\\tau` [-]: 1/2 for the quintic, :math:`2/(p + 2)` front-loaded."""
        return 0.5 if self.exponent is None else 2.0 / (self.exponent + 2.0)

    @property
    def t_end(self) -> float:
        """:math:`t_0 + T` [s]."""
        return self.t_start + self.duration

    @property
    def change(self) -> float:
        """:math:`\\Delta\\omega = \\omega_1 - \\omega_0` [rad/s]."""
        return self.w_end - self.w_start

    @property
    def peak_rate(self) -> float:
        """Largest :math:`|\\dot\\omega|` [rad/s^2]: :math:`15|\\Delta\\omega|/(8T)`."""
        if self.exponent is not None:
            p = self.exponent
            return float(front_loaded(1.0 / p, p, 1)) * abs(self.change) / self.duration
        return 1.875 * abs(self.change) / self.duration

    @property
    def peak_acceleration(self) -> float:
        """Largest :math:`|\\ddot\\omega|` [rad/s^3]: :math:`10|\\Delta\\omega|/(\\sqrt3 T^2)`."""
        if self.exponent is not None:  # at the start, s'' = p (p + 1)
            return self.exponent * (self.exponent + 1.0) * abs(self.change) / self.duration**2
        return 10.0 / math.sqrt(3.0) * abs(self.change) / self.duration**2

    def _tau(self, t):
        return (np.asarray(t, dtype=float) - self.t_start) / self.duration

    def value(self, t):
        """:math:`\\omega(t)` [rad/s]."""
        return self.w_start + self.change * self.shape(self._tau(t), 0)

    def derivative(self, t):
        """:math:`\\dot\\omega(t)` [rad/s^2]."""
        return self.change / self.duration * self.shape(self._tau(t), 1)

    def second_derivative(self, t):
        """:math:`\\ddot\\omega(t)` [rad/s^3]."""
        return self.change / self.duration**2 * self.shape(self._tau(t), 2)

    def third_derivative(self, t):
        """:math:`\\dddot\\omega(t)` [rad/s^4] (the jerk of the speed; a step at both ends)."""
        return self.change / self.duration**3 * self.shape(self._tau(t), 3)

    def sample(self, t0: float, dt: float, n: int, order: int = 0) -> np.ndarray:
        """The profile (or its ``order``-th time derivative) at :math:`t_0 + k\\,dt`, :math:`k = 0..n-1`.

        For an MPC reference over a horizon of ``n`` steps of ``dt`` seconds.

        Raises
        ------
        ProfileError
            For ``dt <= 0``, ``n < 1`` or an order outside 0..3.
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ProfileError(f"sample step dt must be positive [s], found {dt!r}")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ProfileError(f"number of samples n must be a positive integer, found {n!r}")
        t = float(t0) + dt * np.arange(int(n))
        scale = self.change / self.duration**order if order in (0, 1, 2, 3) else None
        if scale is None:
            raise ProfileError(f"derivative order must be 0, 1, 2 or 3, found {order!r}")
        shape = self.shape(self._tau(t), order)
        return np.asarray(self.w_start + scale * shape if order == 0 else scale * shape, dtype=float)
