"""The landing of a power-off downshift's speed phase on the synchronisation band (issue 13).

The speed phase of a TSS shift ends when the oncoming element's slip enters the phase machine's
band :math:`b` (:attr:`~shift_control.strategy.PhaseSettings.slip_band`, 10 rpm), not when the
profile ends.  The quintic profile :math:`s_r` from :math:`|s_0|` to :math:`-s_l` (landing slip)
in :math:`T` enters that band at :math:`\\tau_b T` with

.. math:: 1 - m(\\tau_b) = \\frac{b + s_l}{|s_0| + s_l}, \\qquad m(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5,

about :math:`0.82\\,T` for a 34 rad/s slip, at a slip rate of about :math:`30(1-\\tau_b)^2\\tau_b^2
(|s_0| + s_l)/T` (55 rad/s^2 on the 6 -> 5 at 2000 rpm).  A law that tracks the profile closely
(the MIMO MPC of a PFDS) therefore ends its speed phase 10-20 % before the requested duration, and
the oncoming element locks at that rate while the engine is still raised by the blip the rate
asks for (:math:`\\eta J G |\\dot s_r|`, 21 N m there): the inertia torque :math:`J G \\dot s`
that the slipping clutch did not carry steps onto the locked driveline and rings the shuffle
(the MIMO MPC's peak jerk of every PFDS was at that lock, the PID's lagging landing creeps in at a
third of the rate).

:func:`band_landing` plans the profile so that the phase's own end condition is met at the
requested duration: the front-loaded shape :math:`s_p` (:func:`controllers.profiles.front_loaded`,
every derivative up to order :math:`p - 1` zero at the end) stretched to

.. math:: T_p = T / \\tau_{b,p}, \\qquad 1 - s_p(\\tau_{b,p}) = \\frac{b + s_l}{|s_0| + s_l},

so the slip enters the band at :math:`T` with the rate :math:`|\\dot s| = (|s_0| + s_l)\\,
s_p'(\\tau_{b,p})/T_p` and the blip has faded with it.  The input's speed change starts faster
(peak rate :math:`(p+1)(1-1/p)^{p-1}(|s_0| + s_l)/T_p`), which in a PFDS the engine carries up to
full load (:meth:`~shift_control.speed_laws.MPCSpeedLaw.engine_bounds`).
"""

from __future__ import annotations

from dataclasses import replace

from controllers.profiles import SpeedProfile, front_loaded

from .errors import ShiftControlError
from .errors import check_finite as _check

__all__ = ["band_crossing", "band_landing"]


def band_crossing(profile: SpeedProfile, band: float) -> float:
    """The normalised time :math:`\\tau_b \\in (0, 1]` at which ``profile`` enters the slip band ``band`` [rad/s].

    The profile runs from ``w_start`` :math:`= |s_0|` down to ``w_end`` :math:`= -s_l`; the band is
    entered where :math:`w_0 + (w_1 - w_0)\\,s(\\tau_b) = b`, found by bisection on the increasing shape.

    Raises
    ------
    ShiftControlError
        When the profile does not fall from above the band to below it (nothing to land).
    """
    b = _check("slip band", band, positive=True)
    if not (profile.w_start > b > profile.w_end):
        raise ShiftControlError(f"a band landing needs a profile from above the slip band {b:.3g} rad/s to below "
                                f"it; found {profile.w_start:.3g} -> {profile.w_end:.3g} rad/s")
    level = (profile.w_start - b) / (profile.w_start - profile.w_end)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(profile.shape(mid)) < level:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def band_landing(profile: SpeedProfile, band: float, duration: float, exponent: float) -> SpeedProfile:
    """``profile`` re-shaped front-loaded (exponent :math:`p \\ge 2`), stretched to enter ``band`` at ``duration``.

    Parameters
    ----------
    profile
        The speed phase's slip profile (from :math:`|s_0|` to :math:`-s_l`, started at the phase's start).
    band
        The phase machine's synchronisation band :math:`b` [rad/s] (the speed phase ends inside it).
    duration
        The requested (feasible) speed-phase duration :math:`T` [s].
    exponent
        :math:`p` of :func:`controllers.profiles.front_loaded`.

    Returns
    -------
    SpeedProfile
        Same start, end and start time, shape :math:`s_p`, duration :math:`T/\\tau_{b,p}` (module docstring).

    Raises
    ------
    ShiftControlError
        For a non-positive duration, an exponent below 2, or a profile that does not cross the band.
    """
    T = _check("landing duration", duration, positive=True)
    p = _check("landing exponent", exponent)
    if p < 2:
        raise ShiftControlError(f"the landing exponent must be >= 2 (front-loaded profile), found {exponent!r}; "
                                "None keeps the quintic")
    front_loaded(0.5, p)
    shaped = replace(profile, exponent=p)
    return replace(shaped, duration=T / band_crossing(shaped, band))
