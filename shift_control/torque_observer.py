r"""The clutch and output torques a TCU without torque sensors knows, from the shift's derived modes.

The phase machine ends a torque phase when the offgoing clutch's torque falls below a threshold, the
planned path starts its speed phase from the drive level the two clutches carry, a kick-down plans its
release from the offgoing clutch's torque, an STS speed phase takes the filled oncoming clutch's torque as
its disturbance, and the MIMO MPC reads the output torque for its road load.  A production TCU measures
none of these: it has speed sensors, the capacities it commands (pressure to torque through the learnt
friction gain) and the engine torque the engine controller reports.  :class:`TorqueObserver` stands
between the measurement and a shift controller and replaces the plant's clutch and output torques by
what those give through the gearbox's derived modes (the generated functions of
:func:`shift_control.prediction.mode_functions`, engine, pump and turbine lumped into the input member):

.. math::

    \dot y = C B\,u, \qquad T_{r} = D_r\,u, \qquad
    u = (T_{e_1}, \dots, T_{out}, T_{in}), \quad y = (\omega_{in}, \omega_{out}),

in the mode the two swapping elements are in: both slipping (the speed phase, only the staying elements
locked), the offgoing one locked (the old gear: the torque phase and before), or the oncoming one locked
(the new gear).  A slipping element :math:`e` carries its capacity
against its slip, :math:`T_e = c_e\,\operatorname{sgn}(\omega_e)` (a locked element is taken as slipping once
:math:`|\omega_e| > \omega_{band}`, a slipping one as locked once below :math:`\omega_{lock}`: a sensor's
noise does not break a held element loose, a slipping one approaching synchronism keeps its friction torque);
:math:`T_{in}` is the engine's torque
after the intervention as the controller reads it.  The output torque is the one unknown input left; the
measured accelerations give it by least squares over both rows,

.. math::

    T_{out} = \frac{b^T (\dot y - C B\,u_0)}{b^T b}, \qquad b = (C B)_{:,\,out},

(:math:`u_0`: :math:`u` without :math:`T_{out}`), and a locked element's reaction torque is then its row of
:math:`D` (its torque from the engine, the slipping element, the output and the inertias the accelerations
load: the whole gear's dynamics, not its quasi-static share) while it stays within the element's static
capacity (:math:`\mu_s/\mu_d` of its capacity, the pack's); beyond it the element breaks loose, carries its
capacity the reaction's way and is taken as slipping.  :math:`\dot y` is the least-squares slope of
the last ``window`` speed samples (both sensors; at 10 ms, 5 samples: 20 ms behind).  Both swapping
elements locked (a tie-up, one sample at a handover) is statically indeterminate: the oncoming element is
then taken at its capacity, slipping, in the old gear.

The observer records its estimates beside the plant's values while the measurement still has them
(``TorqueObserver.trace``); the controller never sees the plant's torques.  Experiment 6c
(``python -m bondshift.torque_sensing``) measures what the stack loses with them.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .errors import ShiftControlError
from .speed_laws import SignalNames

__all__ = ["TorqueObserver", "TorqueObserverError"]


class TorqueObserverError(ShiftControlError):
    """A torque observer cannot be set up around the given controller, or a measurement lacks a signal it needs."""


def _finite(name: str, value: object, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise TorqueObserverError(f"{name} must be a finite number, found {value!r}")
    if positive and not value > 0:
        raise TorqueObserverError(f"{name} must be positive, found {value!r}")
    return float(value)


class _ModeMap:
    """One mode's numbers: the speed rows :math:`CB` and the reaction rows :math:`D_r` of its locked elements."""

    def __init__(self, params, locked: tuple[str, ...], reactions: tuple[str, ...]):
        from .prediction import gearbox_inputs, mode_functions

        names = gearbox_inputs(params.gearbox)
        _, B, C, D = mode_functions(params, locked, reactions=reactions).continuous()
        self.index = {n: i for i, n in enumerate(names)}
        self.CB = (C @ B)[:2]
        self.D = D[2:]
        self.out = self.index["tau_out"]
        b = self.CB[:, self.out]
        self._b = b / float(b @ b)

    def solve(self, torques: dict[str, float], accel: np.ndarray, t_out: float | None = None
              ) -> tuple[float, np.ndarray]:
        """``(T_out, reactions)`` [N m] for the known input torques (``tau_<e>``, ``tau_in``) and :math:`\\dot y`
        (``t_out`` [N m]: the output torque measured instead)."""
        u = np.zeros(len(self.index))
        for k, v in torques.items():
            u[self.index[k]] = v
        if t_out is None:
            t_out = float(self._b @ (accel - self.CB @ u))
        u[self.out] = t_out
        return t_out, self.D @ u


class _Slope:
    """Least-squares slope of the last ``n`` samples of a signal [unit/s] (0 until two samples)."""

    def __init__(self, n: int):
        self.t: deque[float] = deque(maxlen=n)
        self.y: deque[float] = deque(maxlen=n)

    def __call__(self, t: float, y: float) -> float:
        self.t.append(t)
        self.y.append(y)
        if len(self.t) < 2:
            return 0.0
        tt, yy = np.array(self.t), np.array(self.y)
        tt = tt - tt.mean()
        return float(tt @ (yy - yy.mean()) / (tt @ tt))


class TorqueObserver:
    """Around a shift controller: the clutch and output torques it reads taken from the shift's derived modes.

    ``observer(meas)`` calls the controller on the measurement with the oncoming and offgoing elements' torques
    ``e(<element>)`` and the output torque replaced by the estimates of the module docstring; other attributes
    (``machine``, ``log``, ``stats``, ``on``, ``off``, ``limit`` ...) are the wrapped controller's.

    Parameters
    ----------
    controller
        A shift controller with ``plan``, ``on`` and ``off`` (:class:`~shift_control.closed_loop.ShiftController`,
        :class:`~shift_control.pid_shift.PIDShiftController`).
    params
        The powertrain's parameters (:class:`~gearbox_models.vehicle_parameters.PowertrainParameters`): its gearbox
        and the inertias lumped into the input member.
    signals
        The :class:`~shift_control.speed_laws.SignalNames` the controller reads (default its ``sig``, else the
        defaults with its ``engine_torque_signal``): the speeds and the engine torque the modes use, and the output
        torque's signals and scale, which are replaced.
    slip_band, lock_band
        Slip [rad/s] above which a locked element is taken as slipping, and below which a slipping one is taken
        as locked (``0 < lock_band <= slip_band``; a speed sensor's noise is about 0.2 rad/s).
    window
        Speed samples of the acceleration's slope (>= 2).
    output_torque
        Replace the output torque too (default); False: the output torque is measured (an output-shaft torque
        sensor): the controller reads the plant's, and the reactions are computed with it instead of the
        accelerations.

    Attributes
    ----------
    trace
        Per sample ``(t, T_on, T_off, T_out)`` estimated and ``(T_on, T_off, T_out)`` of the plant where the
        measurement has them (NaN where not) [s, N m]: for plots and tests, not for the controller.
    """

    def __init__(self, controller, params, *, signals: SignalNames | None = None, slip_band: float = 1.0,
                 lock_band: float = 0.1, window: int = 5, output_torque: bool = True):
        for name in ("plan", "on", "off"):
            if not hasattr(controller, name):
                raise TorqueObserverError(f"controller must be a shift controller (with {name!r}), found "
                                          f"{type(controller).__name__}")
        if signals is None:
            signals = getattr(controller, "sig", None)
        if signals is None:
            engine = getattr(controller, "engine_torque_signal", None)
            signals = SignalNames() if engine is None else SignalNames(engine_torque=engine)
        if not isinstance(signals, SignalNames):
            raise TorqueObserverError(f"signals must be SignalNames, found {type(signals).__name__}")
        if isinstance(window, bool) or not isinstance(window, int) or window < 2:
            raise TorqueObserverError(f"window must be an integer >= 2 (speed samples), found {window!r}")
        plan = controller.plan
        self.inner, self.sig = controller, signals
        self.slip_band = _finite("slip_band", slip_band, positive=True)
        self.lock_band = _finite("lock_band", lock_band, positive=True)
        if self.lock_band > self.slip_band:
            raise TorqueObserverError(f"lock_band ({lock_band!r} rad/s) must not exceed slip_band ({slip_band!r} "
                                      "rad/s): an element is locked below the one and slipping above the other")
        self._locked: dict[str, bool] = {}
        stay, on, off = tuple(plan.staying), plan.oncoming, plan.offgoing
        self.elements = (on, off)
        self.modes = {"speed": _ModeMap(params, stay, ()), "old": _ModeMap(params, (*stay, off), (off,)),
                      "new": _ModeMap(params, (*stay, on), (on,))}
        self.share = float(plan.oncoming_static)
        gb = params.gearbox
        self.static = tuple(gb.pack(e).mu_static / gb.pack(e).mu_dynamic for e in self.elements)
        self._slopes = (_Slope(window), _Slope(window))
        self.trace: list[tuple[float, ...]] = []
        self.output_torque = bool(output_torque)

    # --- the estimate ----------------------------------------------------------------------------
    def _value(self, signals, name: str, what: str) -> float:
        try:
            return float(signals[name])
        except KeyError:
            raise TorqueObserverError(f"the torque observer needs the measurement's {name!r} ({what})") from None

    def _held(self, name: str, reaction: float, static: float, capacity: float) -> float:
        """A locked element's torque [N m]: its reaction while within its static capacity; beyond it the element
        breaks loose and carries its (dynamic) capacity the reaction's way, and is taken as slipping from then on."""
        if abs(reaction) <= static:
            return reaction
        self._locked[name] = False
        return math.copysign(capacity, reaction)

    def _is_locked(self, name: str, slip: float) -> bool:
        """Whether ``name`` is taken as locked at ``slip`` [rad/s] (the bands' hysteresis)."""
        was = self._locked.get(name, abs(slip) < self.slip_band)
        now = abs(slip) <= self.slip_band if was else abs(slip) < self.lock_band
        self._locked[name] = now
        return now

    def torques(self, t: float, signals, output_torque: float | None = None) -> tuple[float, float, float]:
        """``(T_on, T_off, T_out)`` [N m] at ``t`` [s] from the measurement's signals (the module docstring);
        ``output_torque`` [N m]: measured, instead of the one the accelerations give."""
        sig = self.sig
        t_in = self._value(signals, sig.engine_torque, "the engine torque")
        y = (self._value(signals, sig.input_speed, "the input speed"),
             self._value(signals, sig.output_speed, "the output speed"))
        accel = np.array([slope(t, v) for slope, v in zip(self._slopes, y, strict=True)])
        on, off = self.inner.on, self.inner.off
        c_on, w_on = (self._value(signals, f"{k}({on})", f"{on}'s capacity and slip") for k in ("cap", "f"))
        c_off, w_off = (self._value(signals, f"{k}({off})", f"{off}'s capacity and slip") for k in ("cap", "f"))
        slip_on, slip_off = math.copysign(c_on, w_on), math.copysign(c_off, w_off)
        on_locked, off_locked = self._is_locked(on, w_on), self._is_locked(off, w_off)
        e_on, e_off = (f"tau_{e}" for e in self.elements)
        hold_on, hold_off = (r * c for r, c in zip(self.static, (c_on, c_off), strict=True))
        if on_locked and not off_locked:
            t_out, (t_on,) = self.modes["new"].solve({e_off: slip_off, "tau_in": t_in}, accel, output_torque)
            return self._held(on, float(t_on), hold_on, c_on), slip_off, t_out
        if off_locked:
            if on_locked:  # a tie-up: the oncoming element at its capacity, up to its new-gear share
                share = self.share * t_in
                slip_on = math.copysign(min(c_on, abs(share)), share)
            t_out, (t_off,) = self.modes["old"].solve({e_on: slip_on, "tau_in": t_in}, accel, output_torque)
            return slip_on, self._held(off, float(t_off), hold_off, c_off), t_out
        t_out, _ = self.modes["speed"].solve({e_on: slip_on, e_off: slip_off, "tau_in": t_in}, accel, output_torque)
        return slip_on, slip_off, t_out

    def __call__(self, meas):
        """One sample: the controller's command on the measurement with the observed torques."""
        from simulator import Measurement

        s = dict(meas.signals)
        sig = self.sig
        plant_out = (sig.output_torque_scale * sum(float(s[k]) for k in sig.output_torque)
                     if all(k in s for k in sig.output_torque) else math.nan)
        if not self.output_torque and not math.isfinite(plant_out):
            raise TorqueObserverError(f"output_torque=False reads the output torque {sig.output_torque!r}; the "
                                      "measurement has no such signals")
        t_on, t_off, t_out = self.torques(float(meas.time), s, None if self.output_torque else plant_out)
        on, off = f"e({self.inner.on})", f"e({self.inner.off})"
        self.trace.append((float(meas.time), t_on, t_off, t_out, float(s.get(on, math.nan)),
                           float(s.get(off, math.nan)), plant_out))
        s[on], s[off] = t_on, t_off
        if self.output_torque:
            first, *rest = sig.output_torque
            s[first] = t_out / sig.output_torque_scale
            for k in rest:
                s[k] = 0.0
        return self.inner(Measurement(meas.time, s, meas.locked))

    def __getattr__(self, name: str):
        if name == "inner":  # not yet set (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)
