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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ProfileError", "SpeedProfile", "minimum_jerk"]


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
    """

    w_start: float
    w_end: float
    duration: float
    t_start: float = 0.0

    def __post_init__(self):
        for name in ("w_start", "w_end", "duration", "t_start"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ProfileError(f"speed profile {name} must be a finite number, found {v!r}")
            object.__setattr__(self, name, float(v))
        if self.duration <= 0:
            raise ProfileError(f"speed profile duration must be positive [s], found {self.duration}")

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
        return 1.875 * abs(self.change) / self.duration

    @property
    def peak_acceleration(self) -> float:
        """Largest :math:`|\\ddot\\omega|` [rad/s^3]: :math:`10|\\Delta\\omega|/(\\sqrt3 T^2)`."""
        return 10.0 / math.sqrt(3.0) * abs(self.change) / self.duration**2

    def _tau(self, t):
        return (np.asarray(t, dtype=float) - self.t_start) / self.duration

    def value(self, t):
        """:math:`\\omega(t)` [rad/s]."""
        return self.w_start + self.change * minimum_jerk(self._tau(t), 0)

    def derivative(self, t):
        """:math:`\\dot\\omega(t)` [rad/s^2]."""
        return self.change / self.duration * minimum_jerk(self._tau(t), 1)

    def second_derivative(self, t):
        """:math:`\\ddot\\omega(t)` [rad/s^3]."""
        return self.change / self.duration**2 * minimum_jerk(self._tau(t), 2)

    def third_derivative(self, t):
        """:math:`\\dddot\\omega(t)` [rad/s^4] (the jerk of the speed; a step at both ends)."""
        return self.change / self.duration**3 * minimum_jerk(self._tau(t), 3)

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
        shape = minimum_jerk(self._tau(t), order)
        return np.asarray(self.w_start + scale * shape if order == 0 else scale * shape, dtype=float)
