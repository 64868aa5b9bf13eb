"""Shift scenarios on the full powertrain: plant, operating point, controller, results, metrics.

The first scenario is the thesis' case, a 3 -> 4 power-on upshift: C3 offgoing, C1
oncoming, C2 staying applied, lock-up clutch closed.  Operating point [E]: 250 N m engine
torque at 2500 rpm in 3rd (about 55 km/h), on level road.

Every single-step shift of the shift table can be simulated, in each of its types: the
type follows from the direction (derived ratios) and the sign of the engine torque
(:attr:`ShiftScenario.shift_type`).  A positive ``engine_torque`` is a power-on shift (the
pedal is found by inverting the engine map, :func:`~gearbox_models.powertrain.pedal_for_torque`);
a power-off shift is the pedal released, the engine at its drag torque
(:func:`coast_torque`, :meth:`ShiftScenario.coasting`).  ``friction_scale`` and
``actuator_lag_scale`` perturb the plant only (robustness studies): the controllers keep
their nominal models.

Everything symbolic happens here, once, at set-up (derivation of the modes, static
torques of the gears); the simulation itself evaluates generated functions only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cache

import numpy as np

from gearbox_models.actuator import DEFAULT_ACTUATOR, ActuatorParameters, HydraulicActuator
from gearbox_models.friction import friction_model
from gearbox_models.gearboxes import as_gearbox
from gearbox_models.parameters import ClutchPack
from gearbox_models.powertrain import engine_drag_torque, full_load_torque, pedal_for_torque, powertrain
from gearbox_models.shift_table import analyse_gear, shift_elements_of_shift
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, PowertrainParameters, rpm
from shift_control.phases import ShiftType, classify_shift
from shift_control.ramps import RampSettings, RampShiftController
from simulator import FrictionSpec, HybridPlant, HybridSimulator, SimulationOutput
from simulator.hybrid import IdealActuator
from simulator.metrics import completion, compute_metrics, torque_response
from simulator.results import Results

__all__ = [
    "COAST_TOLERANCE",
    "REAL_SENSOR_NOISE_RPM",
    "ScenarioError",
    "SensedController",
    "ShiftRun",
    "ShiftScenario",
    "build_plant",
    "coast_torque",
    "controller_limits",
    "final_locked",
    "final_swap",
    "full_load_limit",
    "gear_capacities",
    "output_speed_signal",
    "pid_for_plan",
    "ramp_controller",
    "ramp_for_plan",
    "run_shift",
    "shift_actuator_parameters",
    "signal_names",
    "steady_state",
    "tidy_signals",
]

REAL_SENSOR_NOISE_RPM = 2.0
r"""Speed-sensor noise of a real TCU [rpm, 1 sigma]: what the adaptation experiment, the noise check and the
tunings assume.

An active (Hall) speed sensor on a ferromagnetic encoder wheel of the shaft (e.g. Continental's
3-wire transmission speed sensor) gives one edge per tooth; with 48 teeth at 2500 rpm that is
2000 edges/s, 20 per 10 ms sample, and the speed is the angle of the whole teeth over the time
between their first and last edges (timer capture, 1 us: 1e-4 of 10 ms, 0.25 rpm).  The error
is then set by the tooth pitch error of a sintered wheel, about 0.5 % of the 7.5 deg pitch at
each end of the 150 deg window, :math:`\sqrt 2 \cdot 0.0375/150 = 0.035\,\%`, 0.9 rpm, plus the
sensor's edge jitter; 2 rpm (0.08 %) is a conservative round value.  The error model, speed from
time-stamped cog edges with the timer's quantization and the wheel's manufacturing (pitch) errors
as the two sources, is that of F. Gustafsson, "Rotational speed sensors: limitations,
pre-processing and automotive applications", *IEEE Instrumentation & Measurement Magazine* 13(2),
16-23, 2010 (doi:10.1109/MIM.2010.5438333); the numbers (48 teeth, 1 us capture, 0.5 % pitch error)
are assumptions of a typical transmission wheel, not quoted from it, so the value is reasoned, not
measured."""

GEARBOX_PREFIX = "gearbox."
LOCKUP = "LU"
LOCKUP_CAPACITY = 1500.0  # [E] N m, a closed lock-up clutch never slips in these scenarios
EXTERNAL_INPUTS = ("pedal", "tau_int", "grade")
DEFAULT_RAMP = RampSettings()
COAST_TOLERANCE = 0.5
"""[N m]: a negative ``engine_torque`` within this of the coast torque is taken as the coast torque."""


class ScenarioError(ValueError):
    """A :class:`ShiftScenario` field out of its range (the message names the field and what is allowed)."""


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def coast_torque(engine_speed_rpm: float, params: PowertrainParameters = DEFAULT_POWERTRAIN) -> float:
    """Engine torque with the pedal released [N m]: minus the drag at ``engine_speed_rpm`` [rpm] (negative)."""
    import sympy as sp

    return -float(engine_drag_torque(sp.Float(rpm(engine_speed_rpm)), params))


def _full_load(engine_speed_rpm: float, params: PowertrainParameters) -> float:
    import sympy as sp

    return float(full_load_torque(sp.Float(rpm(engine_speed_rpm)), params))


def _timing_problem(duration: float, dt: float) -> str | None:
    """Why ``duration`` [s] at sample time ``dt`` [s] cannot be simulated and scored, or None."""
    from simulator.hybrid import timing_error
    from simulator.metrics import jerk_sampling_error

    problem = timing_error(duration, dt)
    if problem is None and jerk_sampling_error(dt):
        problem = f"dt {dt:g} s is too long for the jerk metric: {jerk_sampling_error(dt)}"
    return problem


@dataclass(frozen=True)
class ShiftScenario:
    """One shift at one operating point.

    Attributes
    ----------
    from_gear, to_gear
        Gears of the shift table (a single-swap shift).
    engine_speed_rpm
        Engine speed before the shift [rpm] (lock-up closed: turbine = engine).
    engine_torque
        Engine torque before the shift [N m]: positive (up to the full-load torque at that
        speed) for a power-on shift; for a power-off shift the coast torque
        :func:`coast_torque` (pedal 0, the engine's drag; a value within
        :data:`COAST_TOLERANCE` of it is replaced by it).  Torques between the two (a few
        per cent pedal) are not a scenario: a power-off shift has the pedal released.
    grade
        Road grade [rad].
    duration, dt
        Simulated time and controller sample time [s].
    friction
        Friction model name (see :data:`gearbox_models.friction.FRICTION_MODELS`).
    hydraulic
        Use the hydraulic actuator model for oncoming and offgoing clutches (else ideal).
    friction_scale
        Plant's friction coefficient over the nominal one [-], > 0: every shift element's
        friction torque and static capacity at a given commanded capacity are scaled by it
        (the controllers' capacity requests and the ``cap(..)`` signals stay nominal, as a
        TCU converts torque to pressure with the nominal coefficient).
    actuator_lag_scale
        Plant's hydraulic pressure time constant over the nominal 30 ms [-], > 0 (only with
        ``hydraulic``); the controllers' actuator models are unchanged.
    friction_spread
        Pack-to-pack spread of the friction coefficient [-], in [0, 0.5): each gearbox pack's
        coefficient is ``friction_scale * (1 + friction_spread * u)`` with ``u`` uniform in
        [-1, 1], drawn per pack from ``seed`` (:attr:`pack_friction_scales`).
    fill_volume_scale
        Plant's fill volume of the oncoming and offgoing actuators over the nominal [-], > 0: at
        the same fill flow the fill time (kiss point) scales with it (only with ``hydraulic``).
    torque_estimate_scale
        The TCU's engine-torque signal over the true engine torque [-], > 0: the measurement
        ``e(engine_torque)`` the controller sees is scaled by it in every sample, and the
        command's pedal is the driver's (a controller built for the biased operating point is
        the caller's choice); the plant's torque is the true one.
    speed_noise_rpm
        Standard deviation of white noise on every speed the controller reads (turbine, gearbox
        output, the clutch slips) [rpm], >= 0, seeded by ``seed``.
    clutch_torque_sensor
        True (default): the controller reads the shift elements' transmitted torques (the simulator's).  False:
        it has no such sensor and reads what the shift's derived modes give from the engine torque, the
        capacities and the output-shaft torque (:class:`~shift_control.torque_observer.TorqueObserver`,
        experiment 6c); the controller must then be a shift controller (with a plan).
    seed
        Seed of the pack spread and of the sensor noise (an integer >= 0).
    noise_draw
        Which draw of the sensor noise (an integer >= 0; 0 the first): the shifts of a sequence
        on one plant (one ``seed``: the same packs) each get their own noise.
    gearbox
        A library gearbox name (``seven-speed``, ``zf-8hp70``) or a gearbox file; the
        powertrain of ``params`` is rebuilt around it.  Empty: the gearbox of ``params`` (the
        thesis' 7-speed by default).
    params
        The powertrain parameters.

    Raises
    ------
    ScenarioError
        For an unknown gear, a non-positive speed, an engine torque the scenario cannot
        have (the message gives the reachable values), or a bad scale.
    ValueError
        For a shift that is not a single swap (from the shift table).
    """

    from_gear: str = "3"
    to_gear: str = "4"
    engine_speed_rpm: float = 2500.0
    engine_torque: float = 250.0
    grade: float = 0.0
    duration: float = 3.0
    dt: float = 0.01
    friction: str = "coulomb"
    hydraulic: bool = True
    friction_scale: float = 1.0
    actuator_lag_scale: float = 1.0
    friction_spread: float = 0.0
    fill_volume_scale: float = 1.0
    torque_estimate_scale: float = 1.0
    speed_noise_rpm: float = 0.0
    clutch_torque_sensor: bool = True
    seed: int = 0
    noise_draw: int = 0
    gearbox: str = ""
    params: PowertrainParameters = field(default=DEFAULT_POWERTRAIN, compare=False)

    def __post_init__(self):
        if not isinstance(self.params, PowertrainParameters):
            raise ScenarioError(f"params must be a PowertrainParameters, found {type(self.params).__name__}")
        if self.gearbox:  # a library name or a gearbox file: the powertrain is built around it
            from gearbox_models.gearboxes import load_gearbox

            try:
                gb = load_gearbox(self.gearbox)
            except ValueError as exc:
                raise ScenarioError(f"gearbox: {exc}") from None
            if gb != self.params.gearbox:
                object.__setattr__(self, "params", replace(self.params, gearbox=gb))
        table = self.params.gearbox.table
        for g in (self.from_gear, self.to_gear):
            if g not in table:
                raise ScenarioError(f"unknown gear {g!r} of {self.params.gearbox.name}; gears are {list(table)}")
        # raises for a non-single-step shift
        shift_elements_of_shift(self.from_gear, self.to_gear, self.params.gearbox)
        if not (_finite(self.engine_speed_rpm) and self.engine_speed_rpm > 0):
            raise ScenarioError(f"engine_speed_rpm must be a positive number [rpm], found {self.engine_speed_rpm!r}")
        for name in ("friction_scale", "actuator_lag_scale", "fill_volume_scale", "torque_estimate_scale"):
            v = getattr(self, name)
            if not (_finite(v) and v > 0):
                raise ScenarioError(f"{name} must be a positive number (1 = nominal), found {v!r}")
        if not (_finite(self.friction_spread) and 0 <= self.friction_spread < 0.5):
            raise ScenarioError(f"friction_spread must be a number in [0, 0.5) (0.2 = +-20 % per pack), found "
                                f"{self.friction_spread!r}")
        if not (_finite(self.speed_noise_rpm) and self.speed_noise_rpm >= 0):
            raise ScenarioError(f"speed_noise_rpm must be a non-negative number [rpm], found {self.speed_noise_rpm!r}")
        if not isinstance(self.clutch_torque_sensor, bool):
            raise ScenarioError(f"clutch_torque_sensor must be True or False, found {self.clutch_torque_sensor!r}")
        for name in ("seed", "noise_draw"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ScenarioError(f"{name} must be an integer >= 0, found {v!r}")
        if not _finite(self.grade):
            raise ScenarioError(f"grade must be a finite number [rad], found {self.grade!r}")
        problem = _timing_problem(self.duration, self.dt)  # issue 17: refused before anything runs
        if problem:
            raise ScenarioError(problem)
        from .limits import MAX_SHIFT_DURATION_S, check_duration  # issue 17: an unbounded duration hangs

        check_duration(self.duration, MAX_SHIFT_DURATION_S, "duration", dt=self.dt, error=ScenarioError)
        self._check_interlock()
        object.__setattr__(self, "engine_torque", self._checked_torque())

    @property
    def engine_speed_after_rpm(self) -> float:
        """Engine speed in the new gear at the output speed before the shift [rpm]."""
        return self.engine_speed_rpm * gear_numbers(self.to_gear, self.params)[0] / gear_numbers(
            self.from_gear, self.params)[0]

    def _check_interlock(self) -> None:
        """Refuse what a TCU's interlock refuses: reverse while rolling, and a gear that over-revs the engine."""
        gb = self.params.gearbox
        for g in (self.from_gear, self.to_gear):
            if g not in gb.forward_gears:
                raise ScenarioError(f"interlock: the shift {self.from_gear}->{self.to_gear} engages or leaves {g!r}, "
                                    f"which is not a forward gear, while the car rolls (the engine at "
                                    f"{self.engine_speed_rpm:g} rpm in {self.from_gear}); shift it at standstill")
        limit = self.params.full_load_speeds_rpm[-1]
        for what, speed in (("before", self.engine_speed_rpm), ("after", self.engine_speed_after_rpm)):
            if speed > limit * (1 + 1e-9):
                raise ScenarioError(f"interlock: the engine would turn at {speed:.0f} rpm {what} the shift "
                                    f"{self.from_gear}->{self.to_gear}, above its limit {limit:g} rpm (the end of the "
                                    f"full-load curve); choose a lower speed")

    def _checked_torque(self) -> float:
        """The engine torque, checked against what the engine reaches at the speed (coast snapped)."""
        t = self.engine_torque
        if not _finite(t):
            raise ScenarioError(f"engine_torque must be a finite number [N m], found {t!r}")
        full = _full_load(self.engine_speed_rpm, self.params)
        coast = coast_torque(self.engine_speed_rpm, self.params)
        reachable = (f"at {self.engine_speed_rpm:g} rpm a scenario's engine torque is in (0, {full:.0f}] N m "
                     f"(power-on) or the coast torque {coast:.2f} N m (power-off, pedal 0)")
        if t > full:
            raise ScenarioError(f"engine_torque {t:g} N m is above the full-load {full:.0f} N m; {reachable}")
        if t > 0:
            return float(t)
        if abs(t - coast) <= COAST_TOLERANCE:
            return coast
        raise ScenarioError(f"engine_torque must be positive for a power-on shift or the coast torque for a "
                            f"power-off one, found {t:g} N m; {reachable}")

    @classmethod
    def coasting(cls, from_gear: str = "3", to_gear: str = "4", engine_speed_rpm: float = 2500.0,
                 **fields_) -> ShiftScenario:
        """A power-off scenario: the pedal released, the engine at its drag torque (:func:`coast_torque`).

        ``fields_`` are the other fields (``params`` included).
        """
        params = fields_.get("params", DEFAULT_POWERTRAIN)
        return cls(from_gear=from_gear, to_gear=to_gear, engine_speed_rpm=engine_speed_rpm,
                   engine_torque=coast_torque(engine_speed_rpm, params), **fields_)

    @property
    def pedal(self) -> float:
        """The pedal [-] of the operating point (the engine map inverted; 0 when coasting)."""
        return pedal_for_torque(self.engine_torque, rpm(self.engine_speed_rpm), self.params)

    @property
    def pack_friction_scales(self) -> dict[str, float]:
        """Friction coefficient over the nominal of every gearbox pack [-] (``friction_scale``, the seeded spread)."""
        packs = sorted(self.params.gearbox.packs)
        if not self.friction_spread:
            return {e: float(self.friction_scale) for e in packs}
        u = np.random.default_rng([self.seed, 1]).uniform(-1.0, 1.0, len(packs))
        return {e: float(self.friction_scale * (1.0 + self.friction_spread * x)) for e, x in zip(packs, u, strict=True)}

    @property
    def upshift(self) -> bool:
        """True when the new gear's derived ratio is the smaller one."""
        return gear_numbers(self.to_gear, self.params)[0] < gear_numbers(self.from_gear, self.params)[0]

    @property
    def shift_type(self) -> ShiftType:
        """POUS, PODS, PFUS or PFDS, from the direction and the sign of the engine torque."""
        return classify_shift(self.upshift, self.engine_torque)


def build_plant(friction: str = "coulomb", params: PowertrainParameters = DEFAULT_POWERTRAIN,
                friction_scale: float = 1.0, atol: float = 1e-9,
                pack_scales: tuple[tuple[str, float], ...] = ()) -> HybridPlant:
    """The hybrid powertrain plant with one friction law for every shift element (built once per arguments).

    ``friction_scale`` multiplies every gearbox element's friction torque and static
    capacity at a given commanded capacity (the friction coefficient over the nominal one);
    the lock-up clutch keeps its own.  ``atol`` is the integrator's absolute tolerance per
    step on states [rad/s, rad] and energy accumulators [J] (relative tolerance 1e-9).
    ``pack_scales`` (``(pack, scale)`` pairs) replace ``friction_scale`` for the packs named.
    The same values given positionally, by keyword or left at their defaults give the same plant
    (one cache entry: the plant and its modes are built once per process).
    """
    return _build_plant(friction, params, float(friction_scale), float(atol), tuple(pack_scales))


@cache
def _build_plant(friction: str, params: PowertrainParameters, friction_scale: float, atol: float,
                 pack_scales: tuple[tuple[str, float], ...]) -> HybridPlant:
    per_pack = dict(pack_scales)
    graph = powertrain(params)
    specs = {}
    for el in graph.switched:
        if el.name == LOCKUP:
            specs[el.name] = FrictionSpec.coulomb(static_ratio=1.2)
            continue
        pack = params.gearbox.pack(el.name.removeprefix(GEARBOX_PREFIX))
        law = friction_model(friction).for_clutch(pack)
        spec = FrictionSpec.from_law(law)
        scale = per_pack.get(el.name.removeprefix(GEARBOX_PREFIX), friction_scale)
        if scale != 1.0:  # the friction coefficient scaled; the stick band is a slip speed, kept
            spec = replace(spec, torque=spec.torque * scale, static_ratio=spec.static_ratio * scale)
        specs[el.name] = spec
    return HybridPlant(graph, specs, {}, EXTERNAL_INPUTS, atol=atol)


def shift_actuator_parameters(scenario: ShiftScenario) -> ActuatorParameters:
    """The plant's hydraulic actuator parameters: the defaults with the time constant times ``actuator_lag_scale``."""
    if scenario.actuator_lag_scale == 1.0 and scenario.fill_volume_scale == 1.0:
        return DEFAULT_ACTUATOR
    return replace(DEFAULT_ACTUATOR, time_constant=DEFAULT_ACTUATOR.time_constant * scenario.actuator_lag_scale,
                   fill_time=DEFAULT_ACTUATOR.fill_time * scenario.fill_volume_scale)


def output_speed_signal(gearbox) -> str:
    """The gearbox output speed signal of the powertrain (:func:`gearbox_models.powertrain.output_speed_signal`).

    Raises
    ------
    ScenarioError
        When the output member has no inertia.
    """
    from gearbox_models.powertrain import output_speed_signal as signal

    try:
        return signal(gearbox)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def _locked_elements(gear: str, gearbox) -> frozenset[str]:
    return frozenset({*(GEARBOX_PREFIX + e for e in gearbox.table[gear]), LOCKUP})


def initial_state(plant: HybridPlant, scenario: ShiftScenario) -> tuple[dict[str, float], float]:
    """Storage values at the operating point, with the half-shaft twist in quasi-static balance.

    The twist is chosen so that the twist rate does not accelerate (no shuffle at t = 0);
    the engine speed and the vehicle speed follow from the derived gear ratio.

    Returns
    -------
    storage, pedal
        Speeds [rad/s] / effort of the compliance [N m] by element, and the pedal [-] giving
        ``engine_torque`` at the engine speed (:attr:`ShiftScenario.pedal`).
    """
    pedal = scenario.pedal
    storage = steady_state(plant, scenario.from_gear, scenario.engine_speed_rpm, pedal, scenario.grade,
                           scenario.params)
    return storage, pedal


def gear_capacities(plant: HybridPlant, gear: str, gearbox=None) -> dict[str, float]:
    """Capacity of every element holding ``gear`` [N m]: its locked elements at their pack maximum, LU closed.

    ``gearbox`` default: the default gearbox.
    """
    gb = as_gearbox(gearbox)
    locked = _locked_elements(gear, gb)
    return {e: (LOCKUP_CAPACITY if e == LOCKUP else _pack(e, gb).max_dynamic_torque if e in locked else 0.0)
            for e in plant.elements}


def steady_state(plant: HybridPlant, gear: str, engine_speed_rpm: float, pedal: float, grade: float = 0.0,
                 params: PowertrainParameters = DEFAULT_POWERTRAIN) -> dict[str, float]:
    """Storage values in ``gear`` (lock-up closed) at an engine speed [rpm], pedal [-] and grade [rad].

    The engine speed and the vehicle speed follow from the derived gear ratio; the half-shaft
    twist is the one at which the twist rate does not accelerate (no shuffle at t = 0).

    Returns
    -------
    dict
        Speed [rad/s] of every inertia and effort [N m] of the compliance, by element.
    """
    locked = _locked_elements(gear, params.gearbox)
    mode = plant.mode(locked)
    w_e = rpm(engine_speed_rpm)
    ratio = gear_numbers(gear, params)[0]
    v = w_e / (ratio * params.final_drive_ratio) * params.wheel_radius
    u = np.array([pedal, 0.0, grade])
    capacities = gear_capacities(plant, gear, params.gearbox)
    cap = np.array([capacities[e] for e in plant.elements])
    sigma = np.ones(len(plant.elements))
    names = [plant.graph.elements[n] for n in mode.state_elements]
    twist_index = next(i for i, el in enumerate(names) if el.kind == "C")

    def twist_acceleration(theta: float) -> float:
        x = np.zeros(mode.n_x)
        for i, n in enumerate(mode.state_elements):
            x[i] = w_e if n == "engine" else (v if n == "vehicle" else 0.0)
        x[twist_index] = theta
        xd = np.asarray(mode.derivative(x, u, cap, sigma)).ravel()
        y0 = mode.evaluate_outputs(x, u, cap, sigma)
        y1 = mode.evaluate_outputs(x + 1e-3 * xd, u, cap, sigma)
        k = mode.output_index[f"f({names[twist_index].name})"]
        return (y1[k] - y0[k]) / 1e-3

    a0, a1 = twist_acceleration(0.0), twist_acceleration(0.01)
    theta = -a0 * 0.01 / (a1 - a0)
    x = np.zeros(mode.n_x)
    for i, n in enumerate(mode.state_elements):
        x[i] = w_e if n == "engine" else (v if n == "vehicle" else theta)
    return mode.flows_of(x, u, cap, sigma)


def _initial_capacity(element: str, locked: frozenset[str], scenario: ShiftScenario) -> float:
    if element == LOCKUP:
        return LOCKUP_CAPACITY
    if element not in locked:
        return 0.0
    return _pack(element, scenario.params.gearbox).max_dynamic_torque


def _pack(element: str, gearbox) -> ClutchPack:
    return gearbox.pack(element.removeprefix(GEARBOX_PREFIX))


@cache
def gear_numbers(gear: str, params: PowertrainParameters = DEFAULT_POWERTRAIN) -> tuple[float, dict[str, float]]:
    """``(ratio, static torque per unit input of each engaged element)`` of a gear, as numbers.

    Derived once per gear and gearbox (the set-up cost of a scenario).
    """
    a = analyse_gear(gear, params.gearbox)
    return float(a.ratio), {k: float(v) for k, v in a.static_torques.items()}


def ramp_controller(scenario: ShiftScenario, pedal: float, settings: RampSettings = DEFAULT_RAMP, *,
                    input_inertia: float | None = None):
    """The open-loop ramp controller for the scenario's shift and type, levels from the derived gears.

    Parameters
    ----------
    scenario, pedal
        The shift and the pedal of its operating point [-].
    settings
        Timing and levels.
    input_inertia
        Inertia at the input shaft in the speed phase [kg m^2]; default engine, pump and
        turbine plus the gearbox members rigid with the input, reflected (:func:`_input_side_inertia`;
        R3 and C3 in the thesis' gearbox: the baseline of the 3 -> 4 head to head, which is below
        the derived speed-phase inertia, :attr:`shift_control.strategy.ShiftPlan.input_inertia`, of
        every shift).
    """
    p = scenario.params
    off, on, stay = shift_elements_of_shift(scenario.from_gear, scenario.to_gear, p.gearbox)
    (ratio_old, static_old), (ratio_new, static_new) = gear_numbers(scenario.from_gear, p), gear_numbers(
        scenario.to_gear, p
    )
    w_e = rpm(scenario.engine_speed_rpm)
    drop = w_e * (1 - ratio_new / ratio_old)
    if input_inertia is None:
        input_inertia = p.engine_pump_inertia + p.turbine_inertia + _input_side_inertia(p)
    limits = {GEARBOX_PREFIX + e: _pack(e, p.gearbox).max_dynamic_torque for e in (off, on, *stay)}
    limits[LOCKUP] = LOCKUP_CAPACITY
    return RampShiftController(
        oncoming=GEARBOX_PREFIX + on,
        offgoing=GEARBOX_PREFIX + off,
        staying=(*(GEARBOX_PREFIX + e for e in stay), LOCKUP),
        oncoming_static=static_new[on],
        offgoing_static=abs(static_old[off]),
        input_inertia=input_inertia,
        input_torque=scenario.engine_torque,
        speed_drop=drop,
        inputs={"pedal": pedal, "grade": scenario.grade},
        capacity_limit=limits,
        settings=settings,
        shift_type=scenario.shift_type,
    )


def controller_limits(plan) -> dict[str, float]:
    """Largest request per element [N m] for a shift controller of ``plan``: the engaged packs and the lock-up."""
    engaged = (*plan.staying, plan.oncoming, plan.offgoing)
    limits = {GEARBOX_PREFIX + e: plan.capacities[e] for e in engaged}
    limits[LOCKUP] = LOCKUP_CAPACITY
    return limits


def ramp_for_plan(plan, *, inputs: dict[str, float], settings: RampSettings = DEFAULT_RAMP) -> RampShiftController:
    """The ramp baseline for a planned shift (:class:`shift_control.strategy.ShiftPlan`), any type.

    Levels from the plan's static torques and input torque, the speed change from its
    ratios and output speed, the inertia its derived speed-phase inertia plus the external
    one (:attr:`~shift_control.strategy.ShiftPlan.input_inertia`).  ``inputs`` are held (pedal,
    grade); the intervention goes to ``tau_int``.
    """
    staying = tuple(GEARBOX_PREFIX + e for e in sorted(plan.staying))
    return RampShiftController(
        oncoming=GEARBOX_PREFIX + plan.oncoming, offgoing=GEARBOX_PREFIX + plan.offgoing, staying=(*staying, LOCKUP),
        oncoming_static=plan.oncoming_static, offgoing_static=plan.offgoing_static,
        input_inertia=plan.input_inertia, input_torque=plan.input_torque, speed_drop=plan.input_speed_change,
        inputs=inputs, capacity_limit=controller_limits(plan), settings=settings, shift_type=plan.shift_type,
    )


def pid_for_plan(plan, *, inputs: dict[str, float], dt: float = 0.01, gains=None, settings=None):
    """The PID shift controller (:class:`shift_control.pid_shift.PIDShiftController`, every type) for a planned shift.

    Gains and settings default to :data:`shift_control.tunings.DEFAULT_GAINS` and
    :class:`~shift_control.pid_shift.PIDShiftSettings` (tuned over 13 power-on shifts); the slip is
    rebuilt from the measured turbine speed, the lock-up clutch is held closed.
    """
    from shift_control.pid_shift import DEFAULT_GAINS, PIDShiftController, PIDShiftSettings

    limits = controller_limits(plan)
    held = {LOCKUP: limits.pop(LOCKUP)}
    return PIDShiftController(plan, dt=dt, gains=gains or DEFAULT_GAINS, settings=settings or PIDShiftSettings(),
                              element_prefix=GEARBOX_PREFIX, inputs=inputs, capacity_limit=limits, held=held,
                              input_speed_signal="f(turbine)")


def _input_side_inertia(p: PowertrainParameters) -> float:
    """Inertia of the gearbox members rigid with the input, reflected to it [kg m^2].

    :math:`\\sum_m I_m g_m^2` over :func:`~gearbox_models.kinematics.rigid_with_input`
    (the thesis' gearbox: :math:`I_{R3} + I_{C3} (h_3/(1+h_3))^2`).
    """
    from gearbox_models.kinematics import rigid_with_input

    gb = p.gearbox
    inertia = {m: float(v) for m, v in gb.inertias}
    return sum(inertia.get(m, 0.0) * g**2 for m, g in rigid_with_input(gb).items() if gb.has_inertia(m))


ENERGY_GROUPS = {
    "engine_work_J": ("engine_torque",),
    "converter_loss_J": ("converter_fluid", "converter_stator"),
    "road_load_J": ("rolling_resistance", "aero_drag", "grade_force"),
    "halfshaft_damping_J": ("halfshaft_damper",),
}
"""Energy categories: element names whose integrated input power make up each [J]."""


def energy_report(raw: SimulationOutput, plant: HybridPlant) -> dict[str, float]:
    """Energy bookkeeping of a run [J]: where the engine's work went, and the residual.

    ``engine_work_J`` is delivered (positive); the others are absorbed; ``clutch_heat_J``
    is per shift element; ``stored_change_J`` is the change of kinetic and spring energy;
    ``residual_J`` = engine work - everything absorbed - stored change (zero up to the
    integration tolerance).
    """
    e = {k[2:-1]: v for k, v in raw.energy.items()}
    out = {"engine_work_J": -sum(e[n] for n in ENERGY_GROUPS["engine_work_J"])}
    for group, names in ENERGY_GROUPS.items():
        if group != "engine_work_J":
            out[group] = sum(e.get(n, 0.0) for n in names)
    out["clutch_heat_J"] = {n.removeprefix(GEARBOX_PREFIX): e[n] for n in plant.elements}
    out["stored_change_J"] = raw.energy_final_stored - raw.energy_initial_stored
    absorbed = sum(v for k, v in e.items() if k not in plant.storage) + out["engine_work_J"]
    accounted = sum(v for g, v in out.items() if g not in ("engine_work_J", "clutch_heat_J", "stored_change_J"))
    accounted += sum(out["clutch_heat_J"].values())
    out["other_J"] = absorbed - accounted  # every remaining one-port (e.g. grounded members: zero)
    out["residual_J"] = out["engine_work_J"] - accounted - out["other_J"] - out["stored_change_J"]
    return out


@dataclass(frozen=True)
class ShiftRun:
    """A simulated shift: tidy results, metrics and the raw output."""

    scenario: ShiftScenario
    results: Results
    metrics: dict
    raw: SimulationOutput
    wall_time_s: float


def run_shift(scenario: ShiftScenario = ShiftScenario(), controller=None, name: str = "ramp") -> ShiftRun:
    """Simulate ``scenario`` under ``controller``.

    The default controller is the ramp baseline (:func:`ramp_controller`), which runs every
    shift type (TSS ramps for POUS and PFDS, STS ramps for PODS and PFUS).  The metrics'
    ``completed`` is false, with a ``failure_reason``, when a metric is not finite or the
    oncoming element did not end locked (:func:`simulator.metrics.completion`).  A kick-down (PODS)
    also has ``torque_response_s``: the time from the shift's start until the half-shaft torque first
    covers 90 % of its rise to the new gear's level (:func:`simulator.metrics.torque_response`).
    """
    import gc
    import time

    pack_scales = tuple(sorted(scenario.pack_friction_scales.items())) if scenario.friction_spread else ()
    plant = build_plant(scenario.friction, scenario.params, scenario.friction_scale, pack_scales=pack_scales)
    storage, pedal = initial_state(plant, scenario)
    controller = controller or ramp_controller(scenario, pedal)
    if not scenario.clutch_torque_sensor:
        controller = _without_clutch_torque_sensor(controller, scenario)
    if scenario.torque_estimate_scale != 1.0 or scenario.speed_noise_rpm > 0:
        controller = SensedController(controller, scenario, pedal)
    gb = scenario.params.gearbox
    locked = _locked_elements(scenario.from_gear, gb)
    off, on, _ = shift_elements_of_shift(scenario.from_gear, scenario.to_gear, gb)
    hydraulics = shift_actuator_parameters(scenario)
    actuators = {}
    for e in plant.elements:
        if scenario.hydraulic and e.removeprefix(GEARBOX_PREFIX) in (on, off):
            act = HydraulicActuator(clutch=_pack(e, gb), parameters=hydraulics)
            act.reset(_initial_capacity(e, locked, scenario))
            actuators[e] = act
        else:
            actuators[e] = IdealActuator(_initial_capacity(e, locked, scenario))
    sim = HybridSimulator(plant, dt=scenario.dt, actuators=actuators)
    initial_capacity = {e: _initial_capacity(e, locked, scenario) for e in plant.elements}
    # the objects alive now (the plant, the controller, the derived models) out of the cyclic GC's
    # reach while the loop runs: a collection in a sample then scans only what the loop allocated
    frozen = not gc.get_freeze_count()
    if frozen:
        gc.freeze()
    t0 = time.perf_counter()
    try:
        raw = sim.run(scenario.duration, storage, locked, controller, initial_capacity=initial_capacity,
                      initial_inputs={"pedal": pedal, "grade": scenario.grade})
    finally:
        if frozen:
            gc.unfreeze()
    wall = time.perf_counter() - t0
    results = _tidy(raw, scenario, controller, name, plant)
    metrics = compute_metrics(
        results,
        vehicle_acceleration="a_vehicle",
        output_torque="tau_shaft",
        clutch_elements=tuple(e.removeprefix(GEARBOX_PREFIX) for e in plant.elements if e != LOCKUP),
        bounds=_bounds(scenario, plant),
    ).as_dict()
    metrics.update(completion(results, metrics, on))  # a shift whose oncoming element never locked is not completed
    if scenario.shift_type is ShiftType.PODS and results.phases:  # a kick-down's response to the driver's pedal
        metrics["torque_response_s"] = torque_response(results.time, results["tau_shaft"],
                                                       min(p.start for p in results.phases))
    return ShiftRun(scenario, results, metrics, raw, wall)


def _without_clutch_torque_sensor(controller, scenario: ShiftScenario):
    """``controller`` reading the clutch torques from the shift's derived modes
    (:attr:`ShiftScenario.clutch_torque_sensor` False), refused for a controller without a plan."""
    from .torque_sensing import observed

    if not all(hasattr(controller, k) for k in ("plan", "on", "off")):
        raise ScenarioError(f"clutch_torque_sensor=False observes the clutch torques through a shift controller's "
                            f"plan; {type(controller).__name__} has none (use a shift controller, or keep the sensor)")
    return observed(controller, scenario)


class SensedController:
    """What the TCU's sensors make of the plant's signals, around a controller (the scenario's sensor errors).

    The engine-torque signal is scaled by :attr:`ShiftScenario.torque_estimate_scale` (the
    command's pedal is then the driver's, ``pedal``); every speed the controller reads (the
    ``f(..)`` signals of the turbine, the gearbox output member and the shift elements) gets white
    noise of :attr:`ShiftScenario.speed_noise_rpm` (seeded).  Other attributes are the wrapped
    controller's.
    """

    def __init__(self, controller, scenario: ShiftScenario, pedal: float):
        self.inner, self.scale, self.pedal = controller, float(scenario.torque_estimate_scale), float(pedal)
        self.sigma = float(scenario.speed_noise_rpm) * 2 * math.pi / 60
        draw = [scenario.seed, 2] if scenario.noise_draw == 0 else [scenario.seed, 2, scenario.noise_draw]
        self.rng = np.random.default_rng(draw)
        self.speeds = ("f(turbine)", output_speed_signal(scenario.params.gearbox),
                       *(f"f({GEARBOX_PREFIX}{e})" for e in scenario.params.gearbox.packs))

    def __call__(self, meas):
        """One sample of the wrapped controller on the sensed measurement."""
        from simulator import Command, Measurement

        s = dict(meas.signals)
        if self.scale != 1.0:
            s["e(engine_torque)"] = self.scale * s["e(engine_torque)"]
        if self.sigma > 0:
            for k in self.speeds:
                if k in s:
                    s[k] = s[k] + self.sigma * float(self.rng.standard_normal())
        cmd = self.inner(Measurement(meas.time, s, meas.locked))
        if self.scale == 1.0:
            return cmd
        return Command({**cmd.inputs, "pedal": self.pedal}, cmd.capacity)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def _bounds(scenario: ShiftScenario, plant: HybridPlant) -> dict[str, tuple[float, float]]:
    """Limits the controller must respect [N m].

    Each clutch capacity within 0 .. its pack's maximum.  The torque intervention
    ``tau_int`` (a cut when positive) within 0 .. the engine torque in a power-on shift, and
    down to minus the engine's reserve up to its full-load torque (the MIMO MPC raises the
    engine in the handover of a power-on upshift); in a power-off shift it cannot be cut (the
    engine is at its drag with the fuel cut off) but may be raised up to its full-load torque
    (the MIMO MPC's blip in the speed phase of a power-off downshift).
    """
    out = {f"cap_{e.removeprefix(GEARBOX_PREFIX)}": (0.0, _pack(e, scenario.params.gearbox).max_dynamic_torque
                                                     * (1 + 1e-9))
           for e in plant.elements if e != LOCKUP}
    reserve = max(0.0, full_load_limit(scenario) - scenario.engine_torque)
    out["tau_int"] = (-reserve * (1 + 1e-9), max(scenario.engine_torque, 0.0))
    return out


def final_locked(run: ShiftRun) -> frozenset[str]:
    """The elements locked at the end of ``run`` (the initial gear's plus the recorded switches)."""
    locked = set(_locked_elements(run.scenario.from_gear, run.scenario.params.gearbox))
    for sw in run.raw.mode_switches:
        if sw.new == "locked":
            locked.add(sw.element)
        elif sw.old == "locked":
            locked.discard(sw.element)
    return frozenset(locked)


def final_swap(run: ShiftRun) -> tuple[bool, bool]:
    """``(oncoming locked, offgoing released)`` at the end of ``run``: its shift's two elements (from the gearbox's
    shift table) against :func:`final_locked`."""
    sc = run.scenario
    off, on, _ = shift_elements_of_shift(sc.from_gear, sc.to_gear, sc.params.gearbox)
    final = final_locked(run)
    return GEARBOX_PREFIX + on in final, GEARBOX_PREFIX + off not in final


def signal_names(params: PowertrainParameters):
    """The :class:`~shift_control.speed_laws.SignalNames` a shift controller reads in this powertrain: the gearbox's
    output speed signal and the output torque through the final drive."""
    from shift_control.speed_laws import SignalNames

    return SignalNames(output_speed=output_speed_signal(params.gearbox),
                       output_torque_scale=1.0 / params.final_drive_ratio)


def full_load_limit(scenario: ShiftScenario) -> float:
    """The smallest full-load engine torque over the shift's engine speeds [N m] (how far the engine can be raised).

    From the engine speed before the shift (and 5 % above, for a flare) down to the new gear's
    synchronous speed (the full-load curve is linear between its breakpoints, held outside).
    """
    p = scenario.params
    old, _ = gear_numbers(scenario.from_gear, p)
    new, _ = gear_numbers(scenario.to_gear, p)
    lo, hi = sorted((scenario.engine_speed_rpm * new / old, 1.05 * scenario.engine_speed_rpm))
    speeds = np.linspace(lo, hi, 64)
    return float(np.min(np.interp(speeds, p.full_load_speeds_rpm, p.full_load_torques)))


def _tidy(raw: SimulationOutput, scenario: ShiftScenario, controller, name: str, plant: HybridPlant) -> Results:
    signals, units = tidy_signals(raw, plant, scenario.params)
    phases = []
    log = getattr(controller, "log", None)
    if log is not None:
        phases = [(n, a, b) for n, a, b in log.intervals(raw.time[-1]) if n != "DONE"]
    switches = [dict(time=m.time, element=m.element.removeprefix(GEARBOX_PREFIX), old=m.old, new=m.new,
                     reason=m.reason) for m in raw.mode_switches]
    return Results(
        time=raw.time, signals=signals, units=units, mode_switches=switches, phases=phases,
        metadata={"scenario": f"{scenario.from_gear}->{scenario.to_gear}", "controller": name,
                  "energy_J": raw.energy, "friction": scenario.friction,
                  "operating_point": {"engine_speed_rpm": scenario.engine_speed_rpm,
                                      "engine_torque": scenario.engine_torque, "grade": scenario.grade,
                                      "vehicle_speed_kmh": float(signals["v_kmh"][0])},
                  "gear_ratios": {g: gear_numbers(g, scenario.params)[0]
                                  for g in (scenario.from_gear, scenario.to_gear)}},
    )


def tidy_signals(raw: SimulationOutput, plant: HybridPlant,
                 params: PowertrainParameters = DEFAULT_POWERTRAIN) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The named signals of a run and their units.

    ``w_engine_rpm``, ``w_turbine_rpm`` [rpm], ``v_kmh`` [km/h], ``a_vehicle`` [m/s^2],
    ``tau_engine`` (after the intervention), ``tau_shaft``, ``tau_int`` [N m], ``pedal`` [-],
    ``locked_count`` [-], ``w_output_rpm`` (gearbox output shaft) [rpm], ``tau_engine_full_load``
    (the full-load torque at the engine speed) [N m] and per element ``tau_<e>`` [N m], ``w_<e>``
    (slip) [rad/s], ``cap_<e>`` (the actuator's capacity) [N m], ``cmd_<e>`` (the controller's
    capacity command, when recorded) [N m], ``P_heat_<e>`` [W].
    """
    s = raw.signals
    p = params
    to_rpm = 60 / (2 * np.pi)
    signals = {
        "w_engine_rpm": s["f(engine)"] * to_rpm,
        "w_turbine_rpm": s["f(turbine)"] * to_rpm,
        "v_kmh": s["f(vehicle)"] * 3.6,
        "a_vehicle": s["e(vehicle)"] / p.vehicle_mass,
        "tau_engine": s["e(engine_torque)"],
        "tau_shaft": s["e(halfshaft_spring)"] + s["e(halfshaft_damper)"],
        "pedal": s["pedal"],
        "tau_int": s["tau_int"],
        "locked_count": s["mode"],
        "w_output_rpm": (s["f(wheels)"] + s["f(halfshaft_spring)"]) * p.final_drive_ratio * to_rpm,
        "tau_engine_full_load": np.interp(s["f(engine)"] * to_rpm, p.full_load_speeds_rpm, p.full_load_torques),
    }
    units = {"w_engine_rpm": "rpm", "w_turbine_rpm": "rpm", "v_kmh": "km/h", "a_vehicle": "m/s^2",
             "tau_engine": "N m", "tau_shaft": "N m", "pedal": "-", "tau_int": "N m", "locked_count": "-",
             "w_output_rpm": "rpm", "tau_engine_full_load": "N m"}
    for e in plant.elements:
        short = e.removeprefix(GEARBOX_PREFIX)
        signals[f"tau_{short}"] = s[f"e({e})"]
        signals[f"w_{short}"] = s[f"f({e})"]
        signals[f"cap_{short}"] = s[f"cap({e})"]
        if f"cmd({e})" in s:
            signals[f"cmd_{short}"] = s[f"cmd({e})"]
            units[f"cmd_{short}"] = "N m"
        signals[f"P_heat_{short}"] = s[f"e({e})"] * s[f"f({e})"]
        units.update({f"tau_{short}": "N m", f"w_{short}": "rad/s", f"cap_{short}": "N m", f"P_heat_{short}": "W"})
    return signals, units
