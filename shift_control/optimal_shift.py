r"""The least clutch heat a torque-first shift can have: an optimal open-loop schedule on the plant's own modes.

How low can the clutch heat of a shift go at a given speed-phase duration and peak jerk?  Not on a simplified
model: on the simulator's own derived mode functions (:class:`simulator.plant.ModePlant`, generated from the bond
graph), with its actuators and limits, so that the schedule found, played in the simulator, gives the figures it
promises.  A direct multiple-shooting optimal control problem on the sample grid of the controllers (:math:`h`,
10 ms), solved by IPOPT:

.. math::

    \min_{r_{on}, r_{off}, \tau_{int}} \; E = \sum_k h \sum_{e \in \{on, off\},\ e\ \mathrm{slips}}
        |\tau_e\,\omega_e|(x_k)

subject to

* **the plant**: :math:`x_{k+1} = \Phi_m(x_k, u_k, c_k, c_{k+1})`, four-stage Runge-Kutta (two sub-steps) on the
  mode's :math:`\dot x = f_m(x, u, c, \sigma)` with the capacities interpolated linearly over the sample and the
  inputs held, as the simulator does; the mode sequence of a torque-first shift, *torque phase* (staying and
  offgoing elements locked, the oncoming one slipping) for :math:`N_1` samples, *speed phase* (both slipping) for
  :math:`N_2`, then the *new gear*; the state carried over each switch with the flows (no impact: the offgoing
  element breaks loose, the oncoming one locks at zero slip);
* **consistency with the simulator's events**: the offgoing element holds in the torque phase with a margin
  (:math:`|\tau_{off}| \le c^s_{off} - 2 - 0.02\,c_{off}` at every sample and step end, and at
  :data:`HOLD_UNTIL` of the last sample) and breaks loose at the switch released (capacity at most
  :data:`RELEASED`, reaction :data:`BREAK_LOOSE` beyond its static capacity); the oncoming element slips at least
  ``min_slip`` in the speed phase (and above ``synchronised_share`` of its start until ``synchronised_time``),
  reaches zero slip at its end crossing it at :data:`LOCK_SLIP_RATE` or faster, then holds with
  :data:`LOCK_MARGIN`;
* **the actuators** (:class:`gearbox_models.actuator.HydraulicActuator`): capacity
  :math:`c_{k+1} = r_k + (c_k - r_k)\,e^{-h/\tau}` within the pressure rate limit, the request :math:`r` one
  dead time ahead; a release request drives the pressure to zero (capacity stops at 0: the chamber drains), so an
  offgoing request is either a release or non-negative (found in two passes: free, then with the releases fixed);
  the oncoming request at least 1 N m (it stays filled);
* **the engine**: cut at most ``max_cut_fraction`` of its torque, raised at most by ``engine_reserve`` and never
  above its full-load torque at its present speed, back to the driver's torque ``reinstatement`` after the lock;
* **comfort**: the peak of the vehicle jerk as the metric computes it (:func:`simulator.metrics.jerk`, linear in
  the acceleration, so a matrix on the sampled accelerations) at most ``peak_jerk``, and the sample-to-sample jerk
  :math:`|a_{k+1} - a_k|/h` at most ``peak_sample_jerk`` (without it the optimum hides a 25 Hz vibration under the
  metric's 10 Hz filter).

The objective also carries :data:`SMOOTHING` times the squared sample-to-sample changes of the oncoming request and
the intervention (no chatter where the limits leave room).  The torque-phase length :math:`N_1` is searched over
given candidates; the speed phase :math:`N_2` is fixed (the duration compared).  The result is a *feasible*
schedule (IPOPT finds a local optimum): an upper bound on the least heat, and a proof that the heat it reaches is
reachable at those limits.  What it leaves out: measurement, noise
and model error (an open-loop schedule on the nominal plant, not a controller); STS shifts (speed phase first: a
kick-down, a coast upshift) are not built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gearbox_models.actuator import DEFAULT_ACTUATOR, ActuatorParameters, torque_per_pascal
from gearbox_models.parameters import ClutchPack
from gearbox_models.powertrain import ENGINE, ENGINE_TORQUE, VEHICLE
from simulator import Command, HybridPlant
from simulator.metrics import jerk as filtered_jerk

from .errors import ShiftControlError, check_finite
from .phases import Phase
from .ramps import PhaseLog

__all__ = ["OptimalSchedule", "OptimalShiftError", "ReferenceRun", "ScheduleController", "ShiftLimits",
           "jerk_matrix", "optimal_shift", "replay", "sample_jerk"]

SUBSTEPS = 2
"""Runge-Kutta sub-steps per sample (the replay of a simulated run through them matches its accelerations to
1e-3 m/s^2: ``tests/test_optimal_shift.py``)."""

HOLD_MARGIN = (2.0, 0.02)
"""The offgoing element's hold margin in the torque phase: ``(N m, share of its capacity)`` below its static
capacity (the simulator detects a break-loose between samples; without it the element broke loose 20 ms early)."""

LOCK_MARGIN = (5.0, 0.10)
"""The oncoming element's hold margin after the lock ``(N m, share of its capacity)``: at its bare static capacity a
played 1 -> 2 broke loose again 0.17 s after the lock."""

LOCK_SLIP_RATE = 10.0
"""Least rate [rad/s^2] at which the oncoming slip reaches zero: a plan that lands it with zero rate played a slip
that never crossed zero (a 2 -> 3 went on slipping 0.27 s past the planned lock)."""

RELEASED = 0.2
"""Largest offgoing capacity [N m] at the break-loose."""

BREAK_LOOSE = (0.3, 1.0)
"""The offgoing reaction's excess over its static capacity at the break-loose [N m]: it breaks loose with the
oncoming element carrying nearly all the torque.  The simulator breaks it loose where the reaction crosses the
static capacity, slipping the way of its reaction for a moment; with 3 N m there (a 6 -> 7) the played acceleration
left the plan by 0.009 m/s^2, the lock came 3 ms early and the peak jerk after it 12 % high."""

EXPAND = False
"""Expand the problem to SX before IPOPT: measured slower (86 s against 51 s for a row's search), so off."""

SMOOTHING = 1e-6
"""Weight [kJ/(N m)^2] of the squared sample-to-sample changes of the oncoming request and the intervention in the
objective: without it the optimum chatters at the sample rate where the limits leave room (the heat changes by
about 1 %, the schedule plays in the simulator as planned)."""

HOLD_UNTIL = 0.9
"""The offgoing element holds (with :data:`HOLD_MARGIN`) until this share of the torque phase's last sample; it breaks
loose at the sample's end (at 0.75 a played 6 -> 7 broke loose 1.6 ms early and its peak jerk came out 8 % above
the plan's)."""

MIN_ONCOMING_REQUEST = 1.0
"""Least oncoming request [N m] after the preparation (a request of zero would drain its chamber)."""


class OptimalShiftError(ShiftControlError):
    """An optimal schedule asked with bad data, or none found (named in the message)."""


@dataclass(frozen=True)
class ShiftLimits:
    """What the schedule must respect (times [s], torques [N m], jerks [m/s^3]).

    Attributes
    ----------
    slip_duration
        Speed phase: from the offgoing element's break-loose to the oncoming one's lock [s] (rounded to samples).
    peak_jerk
        Largest filtered vehicle jerk (:func:`simulator.metrics.jerk`, as ``peak_jerk_mps3``).
    peak_sample_jerk
        Largest :math:`|a_{k+1} - a_k|/h` of the sampled vehicle acceleration.
    engine_torque
        The driver's engine torque (the cut is at most ``max_cut_fraction`` of the engine's present torque).
    engine_reserve
        How far the engine may be raised above ``engine_torque`` (``tau_int >= -engine_reserve``).
    max_cut_fraction
        Largest cut, a share of the engine's torque before the cut.
    reinstatement
        The intervention is zero from this long after the lock.
    min_slip
        Least oncoming slip in the speed phase before its last sample [rad/s] (no early lock).
    synchronised_time, synchronised_share
        The oncoming slip stays above ``synchronised_share`` of its value at the break-loose for
        ``synchronised_time`` [s] after it (None: no such bound).  With the end of the speed phase alone fixed, the
        least heat takes the slip out early and creeps the last rad/s over the rest of the phase (a 1 -> 2: 99.6 %
        synchronised at 0.57 of the phase, the PID at 0.82): equal duration then means equal time to
        95 % too.
    """

    slip_duration: float
    peak_jerk: float
    peak_sample_jerk: float
    engine_torque: float
    engine_reserve: float
    max_cut_fraction: float = 0.8
    reinstatement: float = 0.15
    min_slip: float = 1.0
    synchronised_time: float | None = None
    synchronised_share: float = 0.05

    def __post_init__(self):
        for name in ("slip_duration", "peak_jerk", "peak_sample_jerk", "reinstatement", "min_slip"):
            _positive(name, getattr(self, name))
        _finite("engine_torque", self.engine_torque)
        if not _finite("engine_reserve", self.engine_reserve) >= 0:
            raise OptimalShiftError(f"engine_reserve must be >= 0 N m, found {self.engine_reserve!r}")
        if self.synchronised_time is not None and not 0 < _positive("synchronised_time", self.synchronised_time) \
                <= self.slip_duration:
            raise OptimalShiftError(f"synchronised_time must be within the slip duration {self.slip_duration} s, "
                                    f"found {self.synchronised_time!r}")
        if not 0 < _finite("synchronised_share", self.synchronised_share) < 1:
            raise OptimalShiftError(f"synchronised_share must be in (0, 1), found {self.synchronised_share!r}")
        if not 0 <= _finite("max_cut_fraction", self.max_cut_fraction) < 1:
            raise OptimalShiftError(f"max_cut_fraction must be in [0, 1), found {self.max_cut_fraction!r}")


@dataclass(frozen=True)
class ReferenceRun:
    """A simulated run of the same shift: its preparation is played before the torque phase, its commands seed the
    search.

    Attributes
    ----------
    time
        Sample times [s] (uniform, from 0).
    requests
        Capacity request per plant element at each sample [N m] (what its controller sent).
    capacities
        Actuator capacity per plant element at each sample [N m].
    inputs
        Every external input of the plant at each sample (``pedal`` [-], ``tau_int`` [N m], ...).
    """

    time: np.ndarray
    requests: Mapping[str, np.ndarray]
    capacities: Mapping[str, np.ndarray]
    inputs: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class OptimalSchedule:
    """The schedule found and what it promises.

    Attributes
    ----------
    dt
        Sample time [s].
    requests, inputs
        Per sample from 0 (as :class:`ReferenceRun`): what :class:`ScheduleController` sends.
    oncoming_capacity, offgoing_capacity
        Planned capacities from the torque phase's start [N m].
    acceleration
        Planned vehicle acceleration at every sample [m/s^2].
    heat
        Planned clutch heat from the torque phase's start [J].
    peak_jerk, peak_sample_jerk
        Of the planned acceleration [m/s^3].
    torque_samples
        :math:`N_1`, the torque phase's length chosen.
    t_prep, t_torque, t_break_loose, t_lock, t_reinstated
        The phases [s].
    candidates
        ``{N_1: heat [J] or None}`` of every torque-phase length tried.
    """

    dt: float
    requests: Mapping[str, np.ndarray]
    inputs: Mapping[str, np.ndarray]
    oncoming_capacity: np.ndarray
    offgoing_capacity: np.ndarray
    acceleration: np.ndarray
    heat: float
    peak_jerk: float
    peak_sample_jerk: float
    torque_samples: int
    t_prep: float
    t_torque: float
    t_break_loose: float
    t_lock: float
    t_reinstated: float
    candidates: Mapping[int, float | None] = field(default_factory=dict)

    def controller(self) -> ScheduleController:
        """A controller that plays this schedule in the simulator."""
        return ScheduleController(self)


class ScheduleController:
    """Plays an :class:`OptimalSchedule` (requests and inputs of the sample), with its phases for the metrics."""

    def __init__(self, schedule: OptimalSchedule):
        self.schedule = schedule
        self.log = PhaseLog()
        self._n = len(next(iter(schedule.inputs.values())))
        self._phases = ((Phase.PREP, schedule.t_prep), (Phase.TORQUE, schedule.t_torque),
                        (Phase.SPEED, schedule.t_break_loose), (Phase.REINST, schedule.t_lock),
                        (Phase.DONE, schedule.t_reinstated))

    def __call__(self, meas) -> Command:
        s, t = self.schedule, float(meas.time)
        k = min(max(round(float(t / s.dt)), 0), self._n - 1)
        entered = len(self.log.entries)
        for phase, start in self._phases[entered:]:
            if t < start - 1e-9:
                break
            self.log.enter(phase, start)
        return Command({n: float(v[k]) for n, v in s.inputs.items()}, {e: float(v[k]) for e, v in s.requests.items()})


def _positive(name: str, v: object) -> float:
    return check_finite(name, v, positive=True, error=OptimalShiftError)


def _finite(name: str, v: object) -> float:
    return check_finite(name, v, error=OptimalShiftError)


def jerk_matrix(n: int, dt: float, relative_floor: float = 1e-5) -> ca.DM:
    """The metric's filtered jerk of ``n`` accelerations sampled every ``dt`` as a (banded, sparse) matrix.

    :func:`simulator.metrics.jerk` is linear in the acceleration (odd extension, zero-phase Butterworth, central
    differences), so its column ``i`` is the jerk of the ``i``-th unit sample; entries below ``relative_floor`` of
    the largest (the filter's impulse response died out) are dropped.
    """
    t = np.arange(n) * dt
    F = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        F[:, i] = filtered_jerk(t, e)[1]
    F[np.abs(F) < relative_floor * np.abs(F).max()] = 0.0
    return ca.sparsify(ca.DM(F))


def sample_jerk(acceleration: np.ndarray, dt: float) -> float:
    """Largest :math:`|a_{k+1} - a_k|/h` [m/s^3] of a sampled acceleration."""
    a = np.asarray(acceleration, dtype=float)
    return float(np.max(np.abs(np.diff(a)) / dt)) if a.size > 1 else 0.0


def _piecewise_linear(w, speeds: np.ndarray, torques: Sequence[float]):
    """The table's value at ``w`` (held beyond its ends), as an expression smooth enough for IPOPT's kinks."""
    out = float(torques[0])
    for i in range(len(speeds) - 1):
        slope = (torques[i + 1] - torques[i]) / (speeds[i + 1] - speeds[i])
        out = out + slope * (ca.fmin(ca.fmax(w, speeds[i]), speeds[i + 1]) - speeds[i])
    return out


class _Shift:
    """The plant's three modes of a torque-first shift and their one-sample steps."""

    def __init__(self, plant: HybridPlant, oncoming: str, offgoing: str, staying: Sequence[str], dt: float,
                 reference: ReferenceRun):
        for e in (oncoming, offgoing, *staying):
            if e not in plant.elements:
                raise OptimalShiftError(f"{e!r} is not a switchable element of the plant; it has "
                                        f"{', '.join(plant.elements)}")
        missing = [n for n in plant.external_inputs if n not in reference.inputs]
        if missing:
            raise OptimalShiftError(f"the reference run has no input {', '.join(missing)} of the plant")
        self.plant, self.on, self.off, self.dt = plant, oncoming, offgoing, dt
        self.elements = list(plant.elements)
        stay = frozenset(staying)
        self.locked = {"torque": stay | {offgoing}, "speed": stay, "new": stay | {oncoming}}
        self.modes = {k: plant.mode(v) for k, v in self.locked.items()}
        self.reference = reference
        self.vehicle_mass = float(plant.storage_parameter[VEHICLE])

    def inputs(self, k: int, tau_int):
        ref = self.reference.inputs
        return ca.vertcat(*[tau_int if n == "tau_int" else float(ref[n][k]) for n in self.plant.external_inputs])

    def capacities(self, k: int, c_on, c_off):
        ref = self.reference.capacities
        return ca.vertcat(*[c_on if e == self.on else c_off if e == self.off else float(ref[e][k])
                            for e in self.elements])

    def sigma(self, s_on: float, s_off: float) -> ca.DM:
        return ca.DM([s_on if e == self.on else s_off if e == self.off else 1.0 for e in self.elements])

    def _advance(self, mode: str, sigma: ca.DM, x, u, c0, c1, fraction=1.0, begin=0.0):
        """The state from ``begin`` to ``begin + fraction`` of a sample (RK4, :data:`SUBSTEPS` sub-steps, capacities
        :math:`c_0 + (c_1 - c_0) s` at the sample's fraction :math:`s`, inputs held)."""
        m = self.modes[mode]
        h = fraction * self.dt / SUBSTEPS
        for i in range(SUBSTEPS):
            s0, sm, s1 = (begin + fraction * i / SUBSTEPS, begin + fraction * (i + 0.5) / SUBSTEPS,
                          begin + fraction * (i + 1) / SUBSTEPS)

            def f(xx, s):
                return m.derivative(xx, u, c0 + (c1 - c0) * s, sigma)

            k1 = f(x, s0)
            k2 = f(x + h / 2 * k1, sm)
            k3 = f(x + h / 2 * k2, sm)
            k4 = f(x + h * k3, s1)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def _symbols(self, mode: str):
        """The mode and its step's symbols: state, external inputs, capacities at the sample's start and end."""
        m = self.modes[mode]
        nu, nc = len(self.plant.external_inputs), len(self.elements)
        return m, ca.SX.sym("x", m.n_x), ca.SX.sym("u", nu), ca.SX.sym("c0", nc), ca.SX.sym("c1", nc)

    def _heat_rate(self, mode: str, y):
        r"""The swapped elements' :math:`\sum |\tau_e\,\omega_e|` [W] where they slip in ``mode``, from its outputs."""
        ix = self.modes[mode].output_index
        heat = 0
        for e in (self.on, self.off):
            if e not in self.locked[mode]:
                heat = heat + ca.fabs(y[ix[f"e({e})"]] * y[ix[f"f({e})"]])
        return heat

    def piece_function(self, mode: str, sigma: ca.DM) -> ca.Function:
        """``(x, u, c0, c1, begin, fraction) -> (x+, a_vehicle, heat rate)``: part of a sample (a replay's steps split
        at the recorded switches)."""
        m, x, u, c0, c1 = self._symbols(mode)
        begin, fraction = ca.SX.sym("begin"), ca.SX.sym("fraction")
        xn = self._advance(mode, sigma, x, u, c0, c1, fraction, begin)
        y = m.symbolic_outputs(x, u, c0 + (c1 - c0) * begin, sigma)
        return ca.Function(f"{mode}_piece", [x, u, c0, c1, begin, fraction],
                           [xn, y[m.output_index[f"e({VEHICLE})"]] / self.vehicle_mass, self._heat_rate(mode, y)])

    def guard_within(self, sigma: ca.DM, fraction: float) -> ca.Function:
        """``(x, u, c0, c1) -> (guard_off, its capacity)`` of the torque phase's mode after ``fraction`` of the
        sample."""
        m, x, u, c0, c1 = self._symbols("torque")
        xf = self._advance("torque", sigma, x, u, c0, c1, fraction)
        cf = c0 + (c1 - c0) * fraction
        g = m.symbolic_guards(xf, u, cf, sigma)
        i_off = self.elements.index(self.off)
        return ca.Function("guard_within", [x, u, c0, c1], [g[i_off], cf[i_off]])

    def step_function(self, mode: str, sigma: ca.DM) -> ca.Function:
        """``(x, u, c0, c1) -> (x+, a_vehicle, heat rate, guard_on, guard_off, engine torque, engine speed, guard_on
        rate)``."""
        m, x, u, c0, c1 = self._symbols(mode)
        xn = self._advance(mode, sigma, x, u, c0, c1)
        y = m.symbolic_outputs(x, u, c0, sigma)
        g = m.symbolic_guards(x, u, c0, sigma)
        ix = m.output_index
        i_on, i_off = self.elements.index(self.on), self.elements.index(self.off)
        # the oncoming guard's rate (its signed slip's, where it slips): the flows do not depend on the capacities
        rate = ca.jtimes(g[i_on], x, m.derivative(x, u, c0, sigma))
        return ca.Function(f"{mode}_step", [x, u, c0, c1],
                           [xn, y[ix[f"e({VEHICLE})"]] / self.vehicle_mass, self._heat_rate(mode, y), g[i_on],
                            g[i_off], y[ix[f"e({ENGINE_TORQUE})"]], y[ix[f"f({ENGINE})"]], rate])

    def switch(self, a: str, b: str, x, u):
        """The state of mode ``b`` with the flows of mode ``a`` (compliances kept)."""
        ma, mb = self.modes[a], self.modes[b]
        flows = ma.symbolic_flows(x, u)
        inertias = list(self.plant.inertias)
        return ca.vertcat(*[flows[inertias.index(n)] if n in inertias else x[ma.state_elements.index(n)]
                            for n in mb.state_elements])


def _slip_signs(shift: _Shift, x0: np.ndarray, start: Mapping[str, float], k0: int = 0) -> tuple[float, float]:
    """The oncoming element's slip sign at the torque phase's start and the offgoing one's in the new gear."""
    ref = shift.reference
    u = shift.inputs(k0, float(ref.inputs["tau_int"][k0]))
    c = shift.capacities(k0, 0.0, 0.0)
    ones = shift.sigma(1.0, 1.0)
    m = shift.modes["torque"]
    y = m.symbolic_outputs(x0, u, c, ones)
    s_on = float(np.sign(float(y[m.output_index[f"f({shift.on})"]])))
    new = shift.modes["new"]
    # the new gear's state nearest the old speeds (kinetic-energy metric): part of the way to the new gear's speeds,
    # where the offgoing element's slip has the sign it takes in the speed phase
    xn = new.project(start, np.asarray(u, dtype=float).ravel()).state
    y_new = new.symbolic_outputs(xn, u, c, ones)
    s_off = float(np.sign(float(y_new[new.output_index[f"f({shift.off})"]])))
    if s_on == 0.0 or s_off == 0.0:
        raise OptimalShiftError(f"the shift {shift.off} -> {shift.on} has no slip to take out at its start")
    return s_on, s_off


@dataclass
class _Problem:
    opti: ca.Opti
    on: ca.MX
    off: ca.MX
    r_on: ca.MX
    r_off: ca.MX
    tau_int: ca.MX
    states: list
    heat: ca.MX
    acceleration: ca.MX
    jerk: ca.MX


def _build(shift: _Shift, steps: Mapping[str, ca.Function], x0: np.ndarray, k0: int, n_torque: int, n_speed: int,
           limits: ShiftLimits, actuators: Mapping[str, tuple[float, float, float]], act: ActuatorParameters,
           prefix_acceleration: np.ndarray, full_load: tuple[np.ndarray, Sequence[float]],
           release: Sequence[bool] | None) -> _Problem:
    ref, dt = shift.reference, shift.dt
    K = len(ref.time) - 1 - k0
    opti = ca.Opti()
    on, off = opti.variable(K + 1), opti.variable(K + 1)
    r_on, r_off, ti = opti.variable(K), opti.variable(K), opti.variable(K)
    lag = math.exp(-dt / act.time_constant)
    (on_max, on_rate, _), (off_max, off_rate, off_kiss) = actuators[shift.on], actuators[shift.off]
    opti.subject_to(on[0] == float(ref.capacities[shift.on][k0]))
    opti.subject_to(off[0] == float(ref.capacities[shift.off][k0]))
    opti.subject_to(opti.bounded(MIN_ONCOMING_REQUEST, r_on, on_max))
    opti.subject_to(on[1:] == r_on + (on[:-1] - r_on) * lag)
    opti.subject_to(opti.bounded(-on_rate, on[1:] - on[:-1], on_rate))
    opti.subject_to(off >= 0)
    for k in range(K):
        if release is not None and release[k]:  # pressure to zero within the rate limit; the capacity stops at 0
            opti.subject_to(r_off[k] == -off_kiss)
            opti.subject_to(off[k + 1] == ca.fmax(off[k] + ca.fmax((-off_kiss - off[k]) * (1 - lag), -off_rate), 0))
        else:
            opti.subject_to(opti.bounded(-off_kiss if release is None else 0.0, r_off[k], off_max))
            opti.subject_to(off[k + 1] == r_off[k] + (off[k] - r_off[k]) * lag)
            opti.subject_to(opti.bounded(-off_rate, off[k + 1] - off[k], off_rate))
    opti.subject_to(opti.bounded(-limits.engine_reserve, ti, max(limits.engine_torque, 0.0)))
    hold = HOLD_MARGIN
    x = ca.DM(x0)
    states, accelerations, heat = [], [], 0
    for j in range(K):
        k = k0 + j
        mode = "torque" if j < n_torque else "speed" if j < n_torque + n_speed else "new"
        u = shift.inputs(k, ti[j])
        c0, c1 = shift.capacities(k, on[j], off[j]), shift.capacities(k + 1, on[j + 1], off[j + 1])
        if j == n_torque:  # the offgoing element breaks loose: its reaction beyond its static capacity
            at_break = steps["torque"](x, u, c0, c1)
            opti.subject_to(opti.bounded(BREAK_LOOSE[0], at_break[4], BREAK_LOOSE[1]))
            # released as it breaks loose: a capacity left would slip it the way of its reaction first (a flare, then
            # a reversal), which the fixed slip sign of the speed phase does not describe
            opti.subject_to(off[j] <= RELEASED)
            slip_0 = at_break[3]  # the oncoming slip then (sigma * slip > 0)
            x = shift.switch("torque", "speed", x, u)
        if j == n_torque + n_speed:  # the oncoming element locks at zero slip, crossing it (the simulator's event)
            at_lock = steps["speed"](x, u, c0, c1)
            opti.subject_to(at_lock[3] == 0)
            opti.subject_to(at_lock[7] <= -LOCK_SLIP_RATE)
            x = shift.switch("speed", "new", x, u)
        xv = opti.variable(x.shape[0])
        opti.subject_to(xv == x)
        states.append(xv)
        xn, a, p, g_on, g_off, engine, w_engine, _ = steps[mode](xv, u, c0, c1)
        accelerations.append(a)
        heat = heat + dt * p
        opti.subject_to(ti[j] <= limits.max_cut_fraction * ca.fmax(engine + ti[j], 0))
        opti.subject_to(engine <= _piecewise_linear(w_engine, *full_load))
        if mode == "torque":
            opti.subject_to(g_on >= 0)
            opti.subject_to(g_off <= -(hold[0] + hold[1] * off[j]))
            if j < n_torque - 1:  # and at the step's end, with its held intervention
                g_end = steps["torque"](xn, u, c1, c1)[4]
                opti.subject_to(g_end <= -(hold[0] + hold[1] * off[j + 1]))
            else:  # the last sample: it holds until HOLD_UNTIL of it (the break-loose at the sample's end)
                g_late, c_late = steps["within"](xv, u, c0, c1)
                opti.subject_to(g_late <= -(hold[0] + hold[1] * c_late))
        if mode != "torque":  # once it broke loose the offgoing element is not applied again
            opti.subject_to(off[j + 1] <= off[j])
        if mode == "speed":
            opti.subject_to(g_on >= (limits.min_slip if j < n_torque + n_speed - 1 else 0.0))
            if limits.synchronised_time is not None and (j - n_torque) * dt < limits.synchronised_time - 1e-9:
                opti.subject_to(g_on >= limits.synchronised_share * slip_0)
            opti.subject_to(g_off >= 0)
        elif mode == "new":  # the oncoming element holds, with the margin of the offgoing one before
            opti.subject_to(g_on <= -(LOCK_MARGIN[0] + LOCK_MARGIN[1] * on[j]))
        x = xn
    settled = n_torque + n_speed + round(float(limits.reinstatement / dt))
    if settled < K:
        opti.subject_to(ti[settled:] == 0)
    acc = ca.vertcat(ca.DM(prefix_acceleration), *accelerations)
    jerk = ca.mtimes(jerk_matrix(acc.shape[0], dt), acc)
    opti.subject_to(opti.bounded(-limits.peak_jerk, jerk, limits.peak_jerk))
    opti.subject_to(opti.bounded(-limits.peak_sample_jerk * dt, acc[1:] - acc[:-1], limits.peak_sample_jerk * dt))
    smooth = ca.sumsqr(r_on[1:] - r_on[:-1]) + ca.sumsqr(ti[1:] - ti[:-1])
    opti.minimize(heat / 1e3 + SMOOTHING * smooth)
    return _Problem(opti, on, off, r_on, r_off, ti, states, heat, acc, jerk)


def _seed(problem: _Problem, shift: _Shift, steps, x0, k0: int, n_torque: int, n_speed: int,
          previous: dict | None) -> None:
    """Initial values: a previous pass's solution, or the reference's capacities and intervention (states simulated
    with them on the mode schedule asked)."""
    opti, ref = problem.opti, shift.reference
    K = len(ref.time) - 1 - k0
    if previous is not None:
        for name, value in previous.items():
            if name != "states":
                opti.set_initial(getattr(problem, name), value)
        for xv, value in zip(problem.states, previous["states"], strict=True):
            opti.set_initial(xv, value)
        return
    on = np.asarray(ref.capacities[shift.on][k0:], dtype=float)
    off = np.asarray(ref.capacities[shift.off][k0:], dtype=float)
    ti = np.asarray(ref.inputs["tau_int"][k0:-1], dtype=float)
    for var, value in ((problem.on, on), (problem.off, off), (problem.tau_int, ti), (problem.r_on, np.maximum(
            on[1:], MIN_ONCOMING_REQUEST)), (problem.r_off, off[1:])):
        opti.set_initial(var, value)
    x = ca.DM(x0)
    for j in range(K):
        k = k0 + j
        mode = "torque" if j < n_torque else "speed" if j < n_torque + n_speed else "new"
        u = shift.inputs(k, ti[j])
        if j == n_torque:
            x = shift.switch("torque", "speed", x, u)
        if j == n_torque + n_speed:
            x = shift.switch("speed", "new", x, u)
        opti.set_initial(problem.states[j], x)
        x = steps[mode](x, u, shift.capacities(k, on[j], off[j]), shift.capacities(k + 1, on[j + 1], off[j + 1]))[0]


def _solve(problem: _Problem, max_iter: int) -> dict | None:
    problem.opti.solver("ipopt", {"print_time": False, "expand": EXPAND},
                        {"print_level": 0, "max_iter": max_iter, "tol": 1e-6, "sb": "yes"})
    try:
        sol = problem.opti.solve()
    except RuntimeError:
        return None
    values = {n: np.atleast_1d(sol.value(getattr(problem, n))) for n in ("on", "off", "r_on", "r_off", "tau_int")}
    values["states"] = [np.atleast_1d(sol.value(x)) for x in problem.states]
    values["heat"] = float(sol.value(problem.heat))
    values["acceleration"] = np.atleast_1d(sol.value(problem.acceleration))
    values["jerk"] = np.atleast_1d(sol.value(problem.jerk))
    return values


def _prefix(shift: _Shift, steps, x0: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
    """The old gear from the start to the torque phase under the reference's commands: state and accelerations."""
    ref = shift.reference
    x, acc = ca.DM(x0), []
    for k in range(k0):
        u = shift.inputs(k, float(ref.inputs["tau_int"][k]))
        c0 = shift.capacities(k, float(ref.capacities[shift.on][k]), float(ref.capacities[shift.off][k]))
        c1 = shift.capacities(k + 1, float(ref.capacities[shift.on][k + 1]), float(ref.capacities[shift.off][k + 1]))
        out = steps["torque"](x, u, c0, c1)
        acc.append(float(out[1]))
        x = out[0]
    return np.asarray(x, dtype=float).ravel(), np.asarray(acc)


def replay(plant: HybridPlant, *, oncoming: str, offgoing: str, staying: Sequence[str], start: Mapping[str, float],
           reference: ReferenceRun, t_break_loose: float, t_lock: float) -> dict:
    """The model of :func:`optimal_shift` driven by a recorded run's capacities and inputs: its prediction.

    The mode switches at the recorded times ``t_break_loose`` and ``t_lock`` [s] (the samples split there).  Returns
    ``acceleration`` (vehicle, at every sample but the last [m/s^2]) and ``heat_J`` (the swapped elements' from 0
    [J]): what the simulator recorded, when the model is right (``tests/test_optimal_shift.py``: a PID's and a MIMO
    MPC's 1 -> 2 within 1e-3 m/s^2 and 0.1 %).
    """
    time = np.asarray(reference.time, dtype=float)
    dt = float(time[1] - time[0])
    shift = _Shift(plant, oncoming, offgoing, staying, dt, reference)
    x = ca.DM(shift.modes["torque"].state_from(start))
    sigma = shift.sigma(*_slip_signs(shift, np.asarray(x).ravel(), start))
    pieces = {m: shift.piece_function(m, sigma) for m in shift.modes}
    caps = reference.capacities
    mode, order = "torque", {"torque": ("speed", float(t_break_loose)), "speed": ("new", float(t_lock))}
    acc, heat = [], 0.0
    for k in range(time.size - 1):
        tau = float(reference.inputs["tau_int"][k])
        u = shift.inputs(k, tau)
        c0 = shift.capacities(k, float(caps[oncoming][k]), float(caps[offgoing][k]))
        c1 = shift.capacities(k + 1, float(caps[oncoming][k + 1]), float(caps[offgoing][k + 1]))
        acc.append(float(pieces[mode](x, u, c0, c1, 0.0, 0.0)[1]))
        begin = 0.0
        while mode in order and order[mode][1] < time[k + 1] - 1e-12:
            split = max(order[mode][1] - time[k], 0.0) / dt
            if split > begin:
                x, _, rate = pieces[mode](x, u, c0, c1, begin, split - begin)
                heat += float(rate) * (split - begin) * dt
                begin = split
            nxt = order[mode][0]
            x = shift.switch(mode, nxt, x, u)
            mode = nxt
        x, _, rate = pieces[mode](x, u, c0, c1, begin, 1.0 - begin)
        heat += float(rate) * (1.0 - begin) * dt
    return {"acceleration": np.asarray(acc), "heat_J": heat}


def optimal_shift(plant: HybridPlant, *, oncoming: str, offgoing: str, staying: Sequence[str],
                  start: Mapping[str, float], reference: ReferenceRun, t_prep: float, t_torque: float,
                  limits: ShiftLimits, packs: Mapping[str, ClutchPack], full_load: tuple[Sequence[float],
                                                                                          Sequence[float]],
                  actuator: ActuatorParameters = DEFAULT_ACTUATOR, torque_samples: Sequence[int] = (9, 15, 21, 27),
                  max_iter: int = 1500) -> OptimalSchedule:
    """The least-heat open-loop schedule of a torque-first shift (module docstring).

    Parameters
    ----------
    plant
        The simulator's plant.
    oncoming, offgoing, staying
        Plant element names: the swapped elements and every element locked through the shift (the lock-up too).
    start
        Storage values at time 0 (:meth:`simulator.plant.ModePlant.state_from`): speeds [rad/s], compliance efforts.
    reference
        A run of the same shift (its preparation until ``t_torque`` is played as it was).
    t_prep, t_torque
        When the preparation and the torque phase start [s] (on the sample grid).
    limits
        :class:`ShiftLimits`.
    packs
        The clutch pack of ``oncoming`` and ``offgoing`` (capacity per pressure, largest capacity).
    full_load
        The engine's full-load table: speeds [rpm] and torques [N m].
    actuator
        The hydraulic actuators' parameters (their dead time a whole number of samples).
    torque_samples
        Torque-phase lengths :math:`N_1` tried [samples].
    max_iter
        IPOPT's iteration limit per solve.

    Raises
    ------
    OptimalShiftError
        Bad data, or no torque-phase length gave a solution (each tried is named).
    """
    time = np.asarray(reference.time, dtype=float)
    if time.ndim != 1 or time.size < 3 or abs(time[0]) > 1e-12:
        raise OptimalShiftError("the reference run's time must be a grid from 0 with at least 3 samples")
    dt = float(time[1] - time[0])
    if not np.allclose(np.diff(time), dt, rtol=0, atol=1e-9):
        raise OptimalShiftError("the reference run's time grid must be uniform")
    delay = actuator.dead_time / dt
    if abs(delay - round(delay)) > 1e-9:
        raise OptimalShiftError(f"the actuators' dead time {actuator.dead_time} s is not a whole number of "
                                f"{dt} s samples")
    delay = round(float(delay))
    k0 = round(float(_positive("t_torque", t_torque) / dt))
    if abs(k0 * dt - t_torque) > 1e-9 or not 0 < k0 < time.size - 2:
        raise OptimalShiftError(f"t_torque {t_torque} s must be a sample instant inside the reference run")
    if not all(isinstance(n, (int, np.integer)) and n > 0 for n in torque_samples) or not torque_samples:
        raise OptimalShiftError(f"torque_samples must be positive whole numbers, found {torque_samples!r}")
    shift = _Shift(plant, oncoming, offgoing, staying, dt, reference)
    for e in (oncoming, offgoing):
        if e not in packs:
            raise OptimalShiftError(f"packs has no clutch pack for {e!r}")
    actuators = {e: (packs[e].max_dynamic_torque, torque_per_pascal(packs[e]) * actuator.rate_limit * dt,
                     torque_per_pascal(packs[e]) * actuator.kiss_pressure) for e in (oncoming, offgoing)}
    n_speed = round(float(limits.slip_duration / dt))
    table = (np.asarray(full_load[0], dtype=float) * math.pi / 30, list(full_load[1]))
    x_start = shift.modes["torque"].state_from(start)
    sigma = shift.sigma(*_slip_signs(shift, x_start, start))
    steps = {m: shift.step_function(m, sigma) for m in shift.modes}
    steps["within"] = shift.guard_within(sigma, HOLD_UNTIL)
    x0, prefix = _prefix(shift, steps, x_start, k0)
    best, candidates = None, {}
    for n_torque in torque_samples:
        if k0 + n_torque + n_speed >= time.size - 2:
            candidates[int(n_torque)] = None
            continue
        found = _search(shift, steps, x0, k0, int(n_torque), n_speed, limits, actuators, actuator, prefix, table,
                        max_iter)
        candidates[int(n_torque)] = None if found is None else found["heat"]
        if found is not None and (best is None or found["heat"] < best[1]["heat"]):
            best = (int(n_torque), found)
    if best is None:
        raise OptimalShiftError(f"no schedule of {offgoing} -> {oncoming} meets the limits ({limits}) with a torque "
                                f"phase of {', '.join(str(n) for n in torque_samples)} samples")
    return _schedule(shift, best[0], n_speed, best[1], k0, delay, t_prep, limits, candidates)


def _search(shift, steps, x0, k0, n_torque, n_speed, limits, actuators, act, prefix, table, max_iter) -> dict | None:
    """Two passes: offgoing requests free in [-kiss, max], then each fixed as a release or a non-negative request."""
    problem = _build(shift, steps, x0, k0, n_torque, n_speed, limits, actuators, act, prefix, table, None)
    _seed(problem, shift, steps, x0, k0, n_torque, n_speed, None)
    found = _solve(problem, max_iter)
    used = None
    for _ in range(2):
        if found is None:
            return None
        release = list(found["r_off"] < -1e-6)
        if release == used:  # the pattern the last pass was solved with: done
            return found
        used = release
        kiss = actuators[shift.off][2]
        seed = {n: found[n] for n in ("on", "off", "r_on", "tau_int", "states")}
        seed["r_off"] = np.where(release, -kiss, np.maximum(found["r_off"], 0.0))
        problem = _build(shift, steps, x0, k0, n_torque, n_speed, limits, actuators, act, prefix, table, release)
        _seed(problem, shift, steps, x0, k0, n_torque, n_speed, seed)
        found = _solve(problem, max_iter)
        if found is not None:
            found["release"] = release
    return found


def _schedule(shift: _Shift, n_torque: int, n_speed: int, found: dict, k0: int, delay: int, t_prep: float,
              limits: ShiftLimits, candidates) -> OptimalSchedule:
    ref, dt = shift.reference, shift.dt
    n = len(ref.time)
    requests = {e: np.array(v, dtype=float) for e, v in ref.requests.items()}
    inputs = {k: np.array(v, dtype=float) for k, v in ref.inputs.items()}
    on_req = found["r_on"]
    off_req = np.where(found["release"], 0.0, np.maximum(found["r_off"], 0.0))
    for j in range(len(on_req)):  # the request acting over sample k0 + j is sent a dead time before
        k = k0 + j - delay
        if 0 <= k < n:
            requests[shift.on][k] = on_req[j]
            requests[shift.off][k] = off_req[j]
    for k in range(k0 + len(on_req) - delay, n):
        requests[shift.on][k] = on_req[-1]
        requests[shift.off][k] = 0.0
    inputs["tau_int"][k0:k0 + len(found["tau_int"])] = found["tau_int"]
    inputs["tau_int"][k0 + len(found["tau_int"]):] = 0.0
    t_break = (k0 + n_torque) * dt
    t_lock = t_break + n_speed * dt
    acc = found["acceleration"]
    return OptimalSchedule(dt=dt, requests=requests, inputs=inputs, oncoming_capacity=found["on"],
                           offgoing_capacity=found["off"], acceleration=acc, heat=found["heat"],
                           peak_jerk=float(np.max(np.abs(found["jerk"]))), peak_sample_jerk=sample_jerk(acc, dt),
                           torque_samples=n_torque, t_prep=float(t_prep), t_torque=k0 * dt, t_break_loose=t_break,
                           t_lock=t_lock, t_reinstated=t_lock + limits.reinstatement, candidates=dict(candidates))
