"""The vehicle from standstill: wheel brake, idle control, stall limit, lock-up schedule, a drive loop.

The pieces a drive from rest needs around the powertrain of :mod:`gearbox_models.powertrain`
(built with its service brake, ``wheel_brake=True``):

* :func:`build_vehicle_plant`: the hybrid plant with the brake as a switched friction
  element on the wheels (Coulomb, static over dynamic ``brake_static_ratio``).  Its slip is
  the wheel speed: when the car stops under the brake the slip reaches zero and the brake
  **locks** like a clutch (the wheels and the car are held, the brake torque is a reaction);
  it breaks loose when the reaction (creep, grade) exceeds its static capacity.  No drift and
  no chatter at zero speed: standstill is a mode, not a speed that is integrated towards zero;
* :class:`IdleSpeedController`: a PI on the engine speed adding torque near idle
  (``idle_speed_rpm``), realised through the engine map (:func:`engine_pedal`), so the
  torque intervention ``tau_int`` stays free for the shift controllers;
* :class:`EngineStallError`, :func:`check_stall`: an engine below ``stall_speed_rpm`` is a
  failed run with the time and the speed, never silent;
* :class:`LockupSchedule`: lock-up engagement and release on vehicle speed and pedal, with
  hysteresis, open in the lowest gears (launch through the converter);
* :class:`VehicleController`: the per-sample loop (a :class:`~simulator.hybrid.HybridSimulator`
  controller) around a driver: holds the gear, schedules and ramps the lock-up, applies the
  brake pedal as brake capacity, runs the idle control and the stall check;
* :func:`standstill_state`, :func:`run_vehicle`: the car at rest in gear with the brake held
  and the engine at idle, and a drive from there.

Example (the driver is any callable of :class:`VehicleState` returning ``(pedal, brake)``,
e.g. :class:`bondshift.driver.TraceDriver`)::

    from bondshift.vehicle import run_vehicle
    run = run_vehicle(lambda s: (0.3, 0.0) if s.time > 1.0 else (0.0, 0.3), duration=10.0, gear="1")
    run.signal("f(vehicle)")      # vehicle speed [m/s]
    run.energy["residual_J"]      # the energy bookkeeping of the drive (scenarios.energy_report)

Parameters marked **[E]** are engineering estimates, **[D]** numerical choices.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from gearbox_models.friction import friction_model
from gearbox_models.powertrain import WHEEL_BRAKE, converter_torques, powertrain
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, PowertrainParameters, kmh, rpm
from simulator import Command, FrictionSpec, HybridPlant, HybridSimulator, Measurement, ModeSwitch, SimulationOutput

__all__ = [
    "BRAKE",
    "ENGINE_SPEED",
    "LOCKUP_CAPACITY",
    "NEVER_LOCKUP",
    "VEHICLE_SPEED",
    "EngineStallError",
    "IdleSpeedController",
    "LockupSchedule",
    "VehicleController",
    "VehicleRun",
    "VehicleState",
    "build_vehicle_plant",
    "check_stall",
    "converter_torques_np",
    "engine_pedal",
    "engine_torque_np",
    "interp1",
    "pedal_for_torque_np",
    "run_vehicle",
    "standstill_state",
]

BRAKE = WHEEL_BRAKE
"""The service brake's element name in the plant (``"brake"``; its capacity ``cap(brake)`` [N m])."""
LOCKUP = "LU"
GEARBOX_PREFIX = "gearbox."
LOCKUP_CAPACITY = 1500.0
"""[E] Capacity of the closed lock-up clutch [N m] (as in :mod:`bondshift.scenarios`)."""
ENGINE_SPEED = "f(engine)"
"""Measurement signal of the engine speed [rad/s]."""
VEHICLE_SPEED = "f(vehicle)"
"""Measurement signal of the vehicle speed [m/s]."""
TURBINE_SPEED = "f(turbine)"
EXTERNAL_INPUTS = ("pedal", "tau_int", "grade")
VEHICLE_ATOL = 1e-6
"""[D] Absolute tolerance of the plant integrator per step (as the pedal cycle's ``CYCLE_ATOL``)."""


# --- the engine map as numbers (fast: once per sample) ---------------------------------------
def interp1(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Linear interpolation of ``(xs, ys)`` at the scalar ``x``, held beyond the ends (:func:`numpy.interp`, faster).

    ``xs`` increasing; plain Python for the once-per-sample calls of the drive loop.
    """
    if x <= xs[0]:
        return float(ys[0])
    if x >= xs[-1]:
        return float(ys[-1])
    k = bisect.bisect_right(xs, x)
    x0, x1 = xs[k - 1], xs[k]
    return float(ys[k - 1] + (ys[k] - ys[k - 1]) * (x - x0) / (x1 - x0))


_BY_IDENTITY: dict[tuple[str, int], tuple[PowertrainParameters, object]] = {}


def _per_params(kind: str, params: PowertrainParameters, make):
    """``make(params)`` cached by the identity of ``params`` (hashing the parameters, gearbox and all, per sample
    would cost more than the sample)."""
    key = (kind, id(params))
    hit = _BY_IDENTITY.get(key)
    if hit is None or hit[0] is not params:
        hit = _BY_IDENTITY[key] = (params, make(params))
    return hit[1]


def _make_curves(params: PowertrainParameters) -> tuple[tuple, tuple, tuple, tuple]:
    return (tuple(rpm(n) for n in params.full_load_speeds_rpm), tuple(params.full_load_torques),
            tuple(rpm(n) for n in params.engine_drag_speeds_rpm), tuple(params.engine_drag_torques))


def _curves(params: PowertrainParameters) -> tuple[tuple, tuple, tuple, tuple]:
    return _per_params("curves", params, _make_curves)


def _full_and_drag(w_e: float, params: PowertrainParameters) -> tuple[float, float]:
    fx, fy, dx, dy = _curves(params)
    return interp1(w_e, fx, fy), interp1(w_e, dx, dy)


def engine_torque_np(pedal: float, w_e: float, params: PowertrainParameters = DEFAULT_POWERTRAIN) -> float:
    """The engine map :func:`~gearbox_models.powertrain.engine_torque_map` as a number [N m], without sympy.

    Parameters
    ----------
    pedal : float
        Engine pedal [-], 0..1.
    w_e : float
        Engine speed [rad/s].
    params : PowertrainParameters
        Full-load and drag curves, coast pedal.

    Returns
    -------
    float
        ``pedal * T_full(w_e) - max(0, 1 - pedal / p_0) * D(w_e)`` [N m].
    """
    full, drag = _full_and_drag(w_e, params)
    return pedal * full - max(0.0, 1.0 - pedal / params.coast_pedal) * drag


def pedal_for_torque_np(torque: float, w_e: float, params: PowertrainParameters = DEFAULT_POWERTRAIN) -> float:
    """The pedal [-] giving ``torque`` [N m] at ``w_e`` [rad/s], saturated to 0..1 (the map inverted, numbers).

    Unlike :func:`~gearbox_models.powertrain.pedal_for_torque` a torque outside the map's range
    is not an error: it gives pedal 0 (below the drag) or 1 (above full load).
    """
    full, drag = _full_and_drag(w_e, params)
    p0 = params.coast_pedal
    if torque >= p0 * full:
        return min(1.0, torque / full)
    return min(1.0, max(0.0, (torque + drag) / (full + drag / p0)))


def _make_converter_function(params: PowertrainParameters):
    import sympy as sp

    wp, wt = sp.symbols("w_p w_t")
    return sp.lambdify((wp, wt), converter_torques(wp, wt, params), "math")


def _converter_function(params: PowertrainParameters):
    return _per_params("converter", params, _make_converter_function)


def converter_torques_np(w_pump: float, w_turbine: float,
                         params: PowertrainParameters = DEFAULT_POWERTRAIN) -> tuple[float, float]:
    """:func:`~gearbox_models.powertrain.converter_torques` as numbers: ``(T_p, T_t)`` [N m] at speeds [rad/s]."""
    t_p, t_t = _converter_function(params)(float(w_pump), float(w_turbine))
    return float(t_p), float(t_t)


# --- idle control and stall --------------------------------------------------------------------
class EngineStallError(RuntimeError):
    """The engine fell below its stall limit: the run failed (the message has the time and the speed).

    Attributes
    ----------
    time : float
        When [s].
    engine_speed_rpm : float
        The engine speed then [rpm].
    """

    def __init__(self, time: float, engine_speed_rpm: float, limit_rpm: float, context: str = ""):
        self.time = time
        self.engine_speed_rpm = engine_speed_rpm
        self.limit_rpm = limit_rpm
        extra = f" ({context})" if context else ""
        super().__init__(f"engine stalled at t = {time:.3f} s: {engine_speed_rpm:.0f} rpm is below the stall limit "
                         f"{limit_rpm:.0f} rpm{extra}")


def check_stall(time: float, w_e: float, params: PowertrainParameters = DEFAULT_POWERTRAIN,
                context: str = "") -> None:
    """Raise :class:`EngineStallError` when the engine speed ``w_e`` [rad/s] is below ``params.stall_speed_rpm``.

    Parameters
    ----------
    time : float
        Simulation time [s] (for the message).
    w_e : float
        Engine speed [rad/s].
    params : PowertrainParameters
        The stall limit.
    context : str
        What the powertrain was doing (gear, lock-up), appended to the message.
    """
    if not w_e >= rpm(params.stall_speed_rpm):  # NaN is a stall too
        raise EngineStallError(time, w_e / rpm(1.0), params.stall_speed_rpm, context)


@dataclass
class IdleSpeedController:
    """PI idle-speed control: engine torque added to the driver's demand near idle [N m].

    :math:`T_{idle} = \\mathrm{sat}_{[0, T_{max}]}\\big(k_p (\\omega_{idle} - \\omega_e) + I\\big)`,
    :math:`\\dot I = k_i (\\omega_{idle} - \\omega_e)` with the integrator clamped to
    :math:`[0, T_{max}]` (anti-windup).  Above idle the error is negative and the torque
    falls to zero within a few samples: the controller only acts at (or near) idle, in
    practice at pedal 0.

    Gains [D]: the idle plant is the engine inertia :math:`J = 0.28` kg m^2 loaded by the
    converter at stall, :math:`\\partial T_p/\\partial\\omega_e = 2\\omega_e/K^2 \\approx 0.7`
    N m s/rad at 750 rpm.  The closed loop :math:`J s^2 + (0.7 + k_p) s + k_i` with
    :math:`k_i = 4.5` N m/rad, :math:`k_p = 1.5` N m s/rad has :math:`\\omega_n = 4` rad/s and
    damping 1 (a settling time under 1.5 s, an idle controller's usual range), far below the
    100 Hz sample rate.

    Attributes
    ----------
    set_point_rpm : float
        Idle speed [rpm].
    kp : float
        Proportional gain [N m s/rad].
    ki : float
        Integral gain [N m/rad].
    max_torque : float
        [E] Most torque the idle control adds [N m] (about a fifth of the low-speed full load).
    integral : float
        Integrator state [N m].
    """

    set_point_rpm: float = DEFAULT_POWERTRAIN.idle_speed_rpm
    kp: float = 1.5
    ki: float = 4.5
    max_torque: float = 60.0
    integral: float = 0.0

    def torque(self, w_e: float, dt: float) -> float:
        """The idle torque [N m] at engine speed ``w_e`` [rad/s], advancing the integrator by ``dt`` [s]."""
        error = rpm(self.set_point_rpm) - w_e
        self.integral = min(self.max_torque, max(0.0, self.integral + self.ki * error * dt))
        return min(self.max_torque, max(0.0, self.kp * error + self.integral))

    def reset(self, integral: float = 0.0) -> None:
        """Set the integrator [N m] (e.g. to the torque that holds idle at the start)."""
        self.integral = min(self.max_torque, max(0.0, float(integral)))


def engine_pedal(driver_pedal: float, idle_torque: float, w_e: float,
                 params: PowertrainParameters = DEFAULT_POWERTRAIN) -> float:
    """The engine's pedal [-]: the driver's demand plus the idle torque, through the engine map.

    Parameters
    ----------
    driver_pedal : float
        The driver's pedal [-], 0..1.
    idle_torque : float
        Torque the idle control adds [N m] (:meth:`IdleSpeedController.torque`).
    w_e : float
        Engine speed [rad/s].
    params : PowertrainParameters
        The engine map.

    Returns
    -------
    float
        ``pedal_for_torque(T(driver_pedal, w_e) + idle_torque)``, in 0..1; the driver's pedal
        itself when the idle torque is zero.
    """
    if idle_torque <= 0.0:
        return driver_pedal
    return pedal_for_torque_np(engine_torque_np(driver_pedal, w_e, params) + idle_torque, w_e, params)


# --- lock-up schedule --------------------------------------------------------------------------
@dataclass(frozen=True)
class LockupSchedule:
    """When the lock-up clutch closes and opens: on vehicle speed and pedal, with hysteresis.

    Closed at or above :math:`v_{close}(p) = v_0 + (v_1 - v_0)\\,p` (``close_kmh`` at pedal 0
    and 1: a harder pedal keeps the converter's torque multiplication longer); once closed it
    stays closed until the speed falls below :math:`v_{close}(p) -` ``hysteresis_kmh``.  Never
    closed below ``min_gear`` (the launch gears run through the converter) nor at a pedal above
    ``open_pedal`` (a kick-down opens it).  Values [E]: closing from about 1200-1500 rpm in 2nd
    at light pedal, usual for a lock-up strategy that favours economy.

    Whatever the speed, it opens when the engine falls below ``min_engine_rpm`` and closes again
    only above ``min_engine_rpm + engine_hysteresis_rpm`` (:meth:`engine_allows`); the drive
    applies that floor during a shift too (when the schedule is otherwise frozen), so a locked
    converter never carries the engine towards its stall limit, e.g. under hard braking in the
    middle of a shift.  [E] 900 rpm: above the warm idle in drive, below the engine speeds of a
    light-pedal cruise in top gear.

    Attributes
    ----------
    min_gear : int
        Lowest gear (number) with the lock-up closed.
    close_kmh : tuple of float
        Closing speed at pedal 0 and at pedal 1 [km/h].
    hysteresis_kmh : float
        Opening speed below the closing speed [km/h].
    open_pedal : float
        Pedal above which it opens [-].
    close_rate, open_rate : float
        Capacity ramps of engagement and release [N m/s].
    min_engine_rpm : float
        Engine speed below which it opens [rpm].
    engine_hysteresis_rpm : float
        Margin above ``min_engine_rpm`` needed to close it again [rpm].
    """

    min_gear: int = 2
    close_kmh: tuple[float, float] = (20.0, 70.0)
    hysteresis_kmh: float = 6.0
    open_pedal: float = 0.9
    close_rate: float = 1500.0
    open_rate: float = 15000.0
    min_engine_rpm: float = 900.0
    engine_hysteresis_rpm: float = 200.0

    def __post_init__(self):
        v0, v1 = self.close_kmh
        if not (0 <= v0 <= v1 and self.hysteresis_kmh >= 0 and self.close_rate > 0 and self.open_rate > 0
                and 0 < self.open_pedal <= 1 and self.min_engine_rpm >= 0 and self.engine_hysteresis_rpm >= 0):
            raise ValueError(f"invalid lock-up schedule {self!r}: need 0 <= close_kmh[0] <= close_kmh[1], "
                             "hysteresis >= 0, positive ramps, open_pedal in (0, 1], min_engine_rpm >= 0 and "
                             "engine_hysteresis_rpm >= 0")

    def engine_allows(self, engine_rpm: float, closed_now: bool) -> bool:
        """Whether the engine speed [rpm] lets the lock-up be (or stay, with ``closed_now``) closed."""
        floor = self.min_engine_rpm if closed_now else self.min_engine_rpm + self.engine_hysteresis_rpm
        return engine_rpm >= floor

    def closed(self, gear: str, speed_kmh: float, pedal: float, closed_now: bool) -> bool:
        """Whether the lock-up clutch should be closed.

        Parameters
        ----------
        gear : str
            The engaged gear (``"1"`` .. ``"7"``; a non-numeric gear keeps it open).
        speed_kmh : float
            Vehicle speed [km/h].
        pedal : float
            Driver's pedal [-].
        closed_now : bool
            Whether it is closed (or closing) now: the hysteresis.
        """
        if not gear.isdigit() or int(gear) < self.min_gear or pedal > self.open_pedal:
            return False
        v0, v1 = self.close_kmh
        threshold = v0 + (v1 - v0) * min(1.0, max(0.0, pedal))
        return speed_kmh >= (threshold - self.hysteresis_kmh if closed_now else threshold)


NEVER_LOCKUP = LockupSchedule(min_gear=99)
"""A schedule that keeps the lock-up clutch open (a drive through the converter)."""


# --- the plant -------------------------------------------------------------------------------
@cache
def build_vehicle_plant(friction: str = "coulomb", params: PowertrainParameters = DEFAULT_POWERTRAIN,
                        atol: float = VEHICLE_ATOL) -> HybridPlant:
    """The hybrid powertrain plant with the wheel brake (built once per arguments).

    Parameters
    ----------
    friction : str
        Friction model of the gearbox shift elements (:data:`gearbox_models.friction.FRICTION_MODELS`).
    params : PowertrainParameters
        The vehicle; the brake is Coulomb with ``brake_static_ratio``, the lock-up clutch
        Coulomb with static ratio 1.2 (as in :func:`bondshift.scenarios.build_plant`).
    atol : float
        Integrator tolerance per step [rad/s, rad, J].

    Returns
    -------
    HybridPlant
        Elements ``LU``, ``gearbox.*`` and ``brake``; external inputs ``pedal``, ``tau_int``, ``grade``.
    """
    graph = powertrain(params, wheel_brake=True)
    specs = {}
    for el in graph.switched:
        if el.name == LOCKUP:
            specs[el.name] = FrictionSpec.coulomb(static_ratio=1.2)
        elif el.name == BRAKE:
            specs[el.name] = FrictionSpec.coulomb(static_ratio=params.brake_static_ratio)
        else:
            pack = params.gearbox.pack(el.name.removeprefix(GEARBOX_PREFIX))
            specs[el.name] = FrictionSpec.from_law(friction_model(friction).for_clutch(pack))
    return HybridPlant(graph, specs, {}, EXTERNAL_INPUTS, atol=atol)


def _gear_elements(gear: str, params: PowertrainParameters) -> frozenset[str]:
    gb = params.gearbox
    if gear not in gb.table:
        raise ValueError(f"unknown gear {gear!r} of {gb.name}; gears are {list(gb.table)}")
    return frozenset(GEARBOX_PREFIX + e for e in gb.table[gear])


def _gear_capacities(plant: HybridPlant, gear: str, params: PowertrainParameters) -> dict[str, float]:
    locked = _gear_elements(gear, params)
    return {e: params.gearbox.pack(e.removeprefix(GEARBOX_PREFIX)).max_dynamic_torque
            for e in plant.elements if e in locked}


def standstill_state(plant: HybridPlant, gear: str = "1", params: PowertrainParameters = DEFAULT_POWERTRAIN,
                     brake_capacity: float = 0.3 * DEFAULT_POWERTRAIN.brake_max_torque,
                     grade: float = 0.0) -> tuple[dict[str, float], frozenset[str]]:
    """The car at rest in ``gear``, brake held, lock-up open, the engine at idle, the half shafts twisted by creep.

    Parameters
    ----------
    plant : HybridPlant
        From :func:`build_vehicle_plant`.
    gear : str
        The engaged gear.
    params : PowertrainParameters
        Idle speed and the vehicle.
    brake_capacity : float
        Brake capacity held [N m]; must hold the creep torque (checked).
    grade : float
        Road grade [rad].

    Returns
    -------
    storage, locked
        Storage values (speed of every inertia [rad/s], effort of the compliance [N m]) and the
        locked elements (the gear's and the brake), for :meth:`simulator.hybrid.HybridSimulator.run`.

    Raises
    ------
    ValueError
        For an unknown gear, or a brake capacity that cannot hold the car.
    """
    locked = _gear_elements(gear, params) | {BRAKE}
    mode = plant.mode(locked)
    w_idle = rpm(params.idle_speed_rpm)
    caps = _gear_capacities(plant, gear, params)
    caps[BRAKE] = brake_capacity
    cap = np.array([caps.get(e, 0.0) for e in plant.elements])
    sigma = np.ones(len(plant.elements))
    t_p = converter_torques_np(w_idle, 0.0, params)[0]
    pedal = engine_pedal(0.0, t_p - engine_torque_np(0.0, w_idle, params), w_idle, params)
    u = np.array([pedal, 0.0, grade])
    kinds = [plant.graph.elements[n].kind for n in mode.state_elements]
    spring = kinds.index("C")
    rigid = [i for i, n in enumerate(mode.state_elements) if n != "engine" and kinds[i] == "I"]
    if len(rigid) != 1:
        raise ValueError(f"the standstill mode of gear {gear!r} has states {mode.state_elements}; expected the "
                         "engine, the gearbox input side and the half-shaft twist")

    def acceleration(q: float) -> float:
        x = np.zeros(mode.n_x)
        x[mode.state_elements.index("engine")] = w_idle
        x[spring] = q
        return float(np.asarray(mode.derivative(x, u, cap, sigma)).ravel()[rigid[0]])

    a0, a1 = acceleration(0.0), acceleration(1e-3)
    q = -a0 * 1e-3 / (a1 - a0)
    x = np.zeros(mode.n_x)
    x[mode.state_elements.index("engine")] = w_idle
    x[spring] = q
    guards = mode.evaluate_guards(x, u, cap, sigma)
    if guards[plant.elements.index(BRAKE)] > 0:
        raise ValueError(f"a brake capacity of {brake_capacity:g} N m does not hold the car in gear {gear!r} at idle "
                         "(creep); raise it")
    return mode.flows_of(x, u, cap, sigma), frozenset(locked)


# --- the loop --------------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleState:
    """What a driver sees at a sample instant (SI units).

    Attributes
    ----------
    time : float
        [s].
    speed : float
        Vehicle speed [m/s].
    engine_speed : float
        [rad/s].
    turbine_speed : float
        [rad/s].
    gear : str
        Engaged gear.
    ratio : float
        Overall ratio engine/turbine to wheels, gear times final drive [-].
    lockup_closed : bool
        Whether the lock-up clutch is locked.
    torque_ratio : float
        Converter torque ratio :math:`T_t/T_p` now (1 with the lock-up locked or at tiny
        pump torque), in [1, 2].
    held : bool
        Whether the brake holds the car (the brake element locked).
    dt : float
        Controller sample time [s].
    """

    time: float
    speed: float
    engine_speed: float
    turbine_speed: float
    gear: str
    ratio: float
    lockup_closed: bool
    torque_ratio: float
    held: bool
    dt: float


Driver = Callable[[VehicleState], tuple[float, float]]
"""The signature of a driver, ``driver(state) -> (pedal, brake_pedal)``.

The state is a :class:`VehicleState`; pedal and brake pedal are 0..1, never both > 0.
"""


class VehicleController:
    """The per-sample controller of a drive: driver, gear hold, lock-up, brake, idle control, stall check.

    Parameters
    ----------
    plant : HybridPlant
        From :func:`build_vehicle_plant`.
    driver : callable
        :data:`Driver`: ``driver(state) -> (pedal, brake_pedal)``.
    gear : str
        The gear held throughout (its elements at their pack maximum).
    params : PowertrainParameters
        The vehicle.
    lockup : LockupSchedule
        Lock-up schedule (default :class:`LockupSchedule`).
    idle : IdleSpeedController or None
        Idle control (default a new one, integrator at the torque that holds idle at stall).
    grade : callable or None
        Road grade [rad] over time [s] (default level).
    dt : float
        Sample time [s] (the simulator's).
    override : callable or None
        ``override(meas, state, command) -> Command``, called last in every sample with the
        :class:`~simulator.hybrid.Measurement`, the :class:`VehicleState` and the command this
        controller made: a shift supervisor replaces the gearbox capacities and ``tau_int``
        there while its shift controller runs (and calls :meth:`set_gear` when the shift ends).

    Attributes
    ----------
    log : dict of list
        Per sample: ``time``, ``driver_pedal``, ``brake_pedal``, ``engine_pedal``,
        ``idle_torque`` [N m], ``lockup_wanted``.
    """

    def __init__(self, plant: HybridPlant, driver: Driver, gear: str = "1",
                 params: PowertrainParameters = DEFAULT_POWERTRAIN, *, lockup: LockupSchedule | None = None,
                 idle: IdleSpeedController | None = None, grade: Callable[[float], float] | None = None,
                 dt: float = 0.01, override: Callable[[Measurement, VehicleState, Command], Command] | None = None):
        self.plant, self.driver, self.params = plant, driver, params
        self.lockup = lockup or LockupSchedule()
        self.idle = idle or _idle_at_stall(params)
        self.grade = grade or (lambda t: 0.0)
        self.dt = dt
        self.override = override
        self.set_gear(gear)
        self.lockup_capacity = 0.0
        self._lockup_wanted = False
        self.log: dict[str, list] = {k: [] for k in ("time", "driver_pedal", "brake_pedal", "engine_pedal",
                                                     "idle_torque", "lockup_wanted")}

    def set_gear(self, gear: str) -> None:
        """Hold ``gear`` from the next sample on: its elements at their pack maximum, the others open.

        An instantaneous swap of the held elements: for the end of a shift run by a supervisor
        (the ``override`` hook), or a gear change at rest.

        Raises
        ------
        ValueError
            For an unknown gear.
        """
        from .scenarios import gear_numbers

        self.capacities = _gear_capacities(self.plant, gear, self.params)
        self.gear = gear
        self.ratio = gear_numbers(gear, self.params)[0] * self.params.final_drive_ratio

    def state(self, meas: Measurement) -> VehicleState:
        """The :class:`VehicleState` of a measurement."""
        lu = LOCKUP in meas.locked
        tr = 1.0
        t_p = meas["e(converter_fluid)"]
        if not lu and t_p > 2.0:
            tr = min(2.0, max(1.0, (t_p - meas["e(converter_stator)"]) / t_p))
        return VehicleState(meas.time, meas[VEHICLE_SPEED], meas[ENGINE_SPEED], meas[TURBINE_SPEED], self.gear,
                            self.ratio, lu, tr, BRAKE in meas.locked, self.dt)

    def __call__(self, meas: Measurement) -> Command:
        """One sample: the :class:`~simulator.hybrid.Command` for the plant (raises :class:`EngineStallError`)."""
        t, w_e = meas.time, meas[ENGINE_SPEED]
        lu_now = LOCKUP in meas.locked
        check_stall(t, w_e, self.params, f"gear {self.gear}, lock-up {'locked' if lu_now else 'open'}")
        state = self.state(meas)
        pedal, brake = self.driver(state)
        pedal, brake = min(1.0, max(0.0, float(pedal))), min(1.0, max(0.0, float(brake)))
        if pedal > 0.0 and brake > 0.0:
            raise ValueError(f"the driver pressed pedal {pedal:.3f} and brake {brake:.3f} at once at t = {t:.3f} s")
        self._lockup_wanted = (self.lockup.closed(self.gear, kmh(state.speed), pedal, self._lockup_wanted)
                               and self.lockup.engine_allows(w_e / rpm(1.0), self._lockup_wanted))
        if self._lockup_wanted:
            self.lockup_capacity = min(LOCKUP_CAPACITY, self.lockup_capacity + self.lockup.close_rate * self.dt)
        else:
            self.lockup_capacity = max(0.0, self.lockup_capacity - self.lockup.open_rate * self.dt)
        idle = self.idle.torque(w_e, self.dt)
        p_engine = engine_pedal(pedal, idle, w_e, self.params)
        for k, v in (("time", t), ("driver_pedal", pedal), ("brake_pedal", brake), ("engine_pedal", p_engine),
                     ("idle_torque", idle), ("lockup_wanted", self._lockup_wanted)):
            self.log[k].append(v)
        caps = {e: self.capacities.get(e, 0.0) for e in self.plant.elements}
        caps[LOCKUP] = self.lockup_capacity
        caps[BRAKE] = brake * self.params.brake_max_torque
        command = Command({"pedal": p_engine, "tau_int": 0.0, "grade": float(self.grade(t))}, caps)
        return self.override(meas, state, command) if self.override else command


def _idle_at_stall(params: PowertrainParameters) -> IdleSpeedController:
    """An idle controller whose integrator holds idle against the converter at stall."""
    w = rpm(params.idle_speed_rpm)
    need = converter_torques_np(w, 0.0, params)[0] - engine_torque_np(0.0, w, params)
    ctl = IdleSpeedController(set_point_rpm=params.idle_speed_rpm)
    ctl.reset(need)
    return ctl


@dataclass
class VehicleRun:
    """A drive: the raw output, the controller's log, the energy bookkeeping.

    Attributes
    ----------
    raw : SimulationOutput
        The simulator's output (``time``, every ``e(..)``/``f(..)``/``cap(..)`` signal, the inputs).
    log : dict of numpy.ndarray
        The controller's per-sample log (:attr:`VehicleController.log`), one value per sample
        (the last repeated for the final instant, as long as ``raw.time``).
    energy : dict
        :func:`bondshift.scenarios.energy_report` of the drive [J] (``engine_work_J``,
        ``residual_J``, ``clutch_heat_J`` with the brake's and the lock-up's heat, ...).
    mode_switches : list of simulator.results.ModeSwitch
        Every lock-up and break-loose of the drive.
    """

    raw: SimulationOutput
    log: dict[str, np.ndarray]
    energy: dict
    mode_switches: list[ModeSwitch] = field(default_factory=list)

    @property
    def time(self) -> np.ndarray:
        """Sample instants [s]."""
        return self.raw.time

    def signal(self, name: str) -> np.ndarray:
        """A recorded signal by name (e.g. ``f(vehicle)`` [m/s], ``f(engine)`` [rad/s], ``cap(brake)`` [N m])."""
        return self.raw.signals[name]

    def switches_of(self, element: str) -> list[ModeSwitch]:
        """The mode switches of one element (e.g. :data:`BRAKE`)."""
        return [s for s in self.mode_switches if s.element == element]


def run_vehicle(driver: Driver, duration: float, gear: str = "1", *, dt: float = 0.01,
                params: PowertrainParameters = DEFAULT_POWERTRAIN, lockup: LockupSchedule | None = None,
                hold_capacity: float | None = None, grade: Callable[[float], float] | None = None,
                friction: str = "coulomb", plant: HybridPlant | None = None,
                override: Callable[[Measurement, VehicleState, Command], Command] | None = None) -> VehicleRun:
    """Drive from standstill in ``gear`` for ``duration`` seconds under ``driver``.

    The car starts at rest, held by the brake (:func:`standstill_state`), the lock-up open,
    the engine at idle.

    Parameters
    ----------
    driver : callable
        :data:`Driver`.
    duration : float
        [s], a whole number of samples.
    gear : str
        The gear held.
    dt : float
        Controller sample time [s].
    params : PowertrainParameters
        The vehicle.
    lockup : LockupSchedule or None
        Default :class:`LockupSchedule` (open in 1st).
    hold_capacity : float or None
        Brake capacity at the start [N m] (default ``0.3 * brake_max_torque``); the driver's
        first brake pedal should match it.
    grade : callable or None
        Road grade [rad] over time [s] (default the driver's ``grade_at`` if it has one, e.g.
        :meth:`bondshift.driver.TraceDriver.grade_at`, else level).
    friction : str
        Friction model of the gearbox elements.
    plant : HybridPlant or None
        A plant from :func:`build_vehicle_plant` (default: built for ``friction``, ``params``).
    override : callable or None
        The ``override`` hook of :class:`VehicleController`.

    Returns
    -------
    VehicleRun

    Raises
    ------
    EngineStallError
        When the engine stalls (the run failed).
    """
    from .scenarios import energy_report

    plant = plant or build_vehicle_plant(friction, params)
    hold = 0.3 * params.brake_max_torque if hold_capacity is None else hold_capacity
    grade = grade or getattr(driver, "grade_at", None)
    g0 = float(grade(0.0)) if grade else 0.0
    storage, locked = standstill_state(plant, gear, params, hold, g0)
    ctl = VehicleController(plant, driver, gear, params, lockup=lockup, grade=grade, dt=dt, override=override)
    caps = {**ctl.capacities, BRAKE: hold}
    sim = HybridSimulator(plant, dt=dt)
    raw = sim.run(duration, storage, locked, ctl, initial_capacity=caps,
                  initial_inputs={"pedal": 0.0, "tau_int": 0.0, "grade": g0})
    log = {k: np.array([*v, v[-1]], dtype=float) for k, v in ctl.log.items()}
    return VehicleRun(raw, log, energy_report(raw, plant), list(raw.mode_switches))
