"""Shift scenarios on the full powertrain: plant, operating point, controller, results, metrics.

The first scenario is the thesis' case, a 3 -> 4 power-on upshift: C3 offgoing, C1
oncoming, C2 staying applied, lock-up clutch closed.  Operating point [E]: 250 N m engine
torque at 2500 rpm in 3rd (about 55 km/h), on level road.

Everything symbolic happens here, once, at set-up (derivation of the modes, static
torques of the gears); the simulation itself evaluates generated functions only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from controllers.ramps import RampSettings, RampShiftController
from gearbox_models.actuator import HydraulicActuator
from gearbox_models.friction import friction_model
from gearbox_models.parameters import DEFAULT_CLUTCHES, ClutchPack
from gearbox_models.powertrain import full_load_torque, powertrain
from gearbox_models.shift_table import SHIFT_TABLE, analyse_gear, shift_elements_of_shift
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, PowertrainParameters, rpm
from simulator import FrictionSpec, HybridPlant, HybridSimulator, SimulationOutput
from simulator.hybrid import IdealActuator
from simulator.metrics import compute_metrics
from simulator.results import Results

__all__ = ["ShiftRun", "ShiftScenario", "build_plant", "ramp_controller", "run_shift"]

GEARBOX_PREFIX = "gearbox."
LOCKUP = "LU"
LOCKUP_CAPACITY = 1500.0  # [E] N m, a closed lock-up clutch never slips in these scenarios
EXTERNAL_INPUTS = ("pedal", "tau_int", "grade")
DEFAULT_RAMP = RampSettings()


@dataclass(frozen=True)
class ShiftScenario:
    """One shift at one operating point.

    Attributes
    ----------
    from_gear, to_gear
        Gears of the shift table (a single-swap shift).
    engine_speed_rpm, engine_torque
        Operating point before the shift [rpm], [N m] (lock-up closed: turbine = engine).
    grade
        Road grade [rad].
    duration, dt
        Simulated time and controller sample time [s].
    friction
        Friction model name (see :data:`gearbox_models.friction.FRICTION_MODELS`).
    hydraulic
        Use the hydraulic actuator model for oncoming and offgoing clutches (else ideal).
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
    params: PowertrainParameters = field(default=DEFAULT_POWERTRAIN, compare=False)

    def __post_init__(self):
        for g in (self.from_gear, self.to_gear):
            if g not in SHIFT_TABLE:
                raise ValueError(f"unknown gear {g!r}; gears are {list(SHIFT_TABLE)}")
        shift_elements_of_shift(self.from_gear, self.to_gear)  # raises for a non-single-step shift
        if self.engine_speed_rpm <= 0 or self.engine_torque <= 0:
            raise ValueError("engine_speed_rpm and engine_torque must be positive for a power-on shift")


@cache
def build_plant(friction: str = "coulomb", params: PowertrainParameters = DEFAULT_POWERTRAIN) -> HybridPlant:
    """The hybrid powertrain plant with one friction law for every shift element (built once)."""
    graph = powertrain(params)
    specs = {}
    for el in graph.switched:
        if el.name == LOCKUP:
            specs[el.name] = FrictionSpec.coulomb(static_ratio=1.2)
            continue
        pack = DEFAULT_CLUTCHES[el.name.removeprefix(GEARBOX_PREFIX)]
        law = friction_model(friction).for_clutch(pack)
        specs[el.name] = FrictionSpec.from_law(law)
    return HybridPlant(graph, specs, {}, EXTERNAL_INPUTS)


def _locked_elements(gear: str) -> frozenset[str]:
    return frozenset({*(GEARBOX_PREFIX + e for e in SHIFT_TABLE[gear]), LOCKUP})


def initial_state(plant: HybridPlant, scenario: ShiftScenario) -> tuple[dict[str, float], float]:
    """Storage values at the operating point, with the half-shaft twist in quasi-static balance.

    The twist is chosen so that the twist rate does not accelerate (no shuffle at t = 0);
    the engine speed and the vehicle speed follow from the derived gear ratio.

    Returns
    -------
    storage, pedal
        Speeds [rad/s] / effort of the compliance [N m] by element, and the pedal [-] giving
        ``engine_torque`` at the engine speed.
    """
    import sympy as sp

    locked = _locked_elements(scenario.from_gear)
    mode = plant.mode(locked)
    p = scenario.params
    w_e = rpm(scenario.engine_speed_rpm)
    ratio = gear_numbers(scenario.from_gear, p)[0]
    v = w_e / (ratio * p.final_drive_ratio) * p.wheel_radius
    full = float(full_load_torque(sp.Float(w_e), p))
    pedal = scenario.engine_torque / full
    if not 0 < pedal <= 1:
        raise ValueError(f"engine torque {scenario.engine_torque} N m is above the full-load {full:.0f} N m")
    u = np.array([pedal, 0.0, scenario.grade])
    cap = np.array([_initial_capacity(e, locked, scenario) for e in plant.elements])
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
    return mode.flows_of(x, u, cap, sigma), pedal


def _initial_capacity(element: str, locked: frozenset[str], scenario: ShiftScenario) -> float:
    if element == LOCKUP:
        return LOCKUP_CAPACITY
    if element not in locked:
        return 0.0
    return _pack(element).max_dynamic_torque


def _pack(element: str) -> ClutchPack:
    return DEFAULT_CLUTCHES[element.removeprefix(GEARBOX_PREFIX)]


@cache
def gear_numbers(gear: str, params: PowertrainParameters = DEFAULT_POWERTRAIN) -> tuple[float, dict[str, float]]:
    """``(ratio, static torque per unit input of each engaged element)`` of a gear, as numbers.

    Derived symbolically once per gear and parameter set (the set-up cost of a scenario).
    """
    sub = params.gearbox.substitutions()
    a = analyse_gear(gear)
    return float(a.ratio.subs(sub)), {k: float(v.subs(sub)) for k, v in a.static_torques.items()}


def ramp_controller(scenario: ShiftScenario, pedal: float, settings: RampSettings = DEFAULT_RAMP):
    """The open-loop ramp controller for the scenario's shift, levels from the derived gears."""
    off, on, stay = shift_elements_of_shift(scenario.from_gear, scenario.to_gear)
    p = scenario.params
    (ratio_old, static_old), (ratio_new, static_new) = gear_numbers(scenario.from_gear, p), gear_numbers(
        scenario.to_gear, p
    )
    w_e = rpm(scenario.engine_speed_rpm)
    drop = w_e * (1 - ratio_new / ratio_old)
    inertia = p.engine_pump_inertia + p.turbine_inertia + _input_side_inertia(p)
    limits = {GEARBOX_PREFIX + e: _pack(GEARBOX_PREFIX + e).max_dynamic_torque for e in (off, on, *stay)}
    limits[LOCKUP] = LOCKUP_CAPACITY
    return RampShiftController(
        oncoming=GEARBOX_PREFIX + on,
        offgoing=GEARBOX_PREFIX + off,
        staying=(*(GEARBOX_PREFIX + e for e in stay), LOCKUP),
        oncoming_static=static_new[on],
        offgoing_static=abs(static_old[off]),
        input_inertia=inertia,
        input_torque=scenario.engine_torque,
        speed_drop=drop,
        inputs={"pedal": pedal, "grade": scenario.grade},
        capacity_limit=limits,
        settings=settings,
    )


def _input_side_inertia(p: PowertrainParameters) -> float:
    """Gearbox inertia on the input side in the speed phase [kg m^2] (R3 and C3 reflected)."""
    g = p.gearbox
    k3 = g.h3 / (1 + g.h3)
    return g.I_R3 + g.I_C3 * k3**2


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
    """Simulate ``scenario`` under ``controller`` (default: the ramp baseline)."""
    import time

    plant = build_plant(scenario.friction, scenario.params)
    storage, pedal = initial_state(plant, scenario)
    controller = controller or ramp_controller(scenario, pedal)
    locked = _locked_elements(scenario.from_gear)
    off, on, _ = shift_elements_of_shift(scenario.from_gear, scenario.to_gear)
    actuators = {}
    for e in plant.elements:
        if scenario.hydraulic and e.removeprefix(GEARBOX_PREFIX) in (on, off):
            act = HydraulicActuator(clutch=_pack(e))
            act.reset(_initial_capacity(e, locked, scenario))
            actuators[e] = act
        else:
            actuators[e] = IdealActuator(_initial_capacity(e, locked, scenario))
    sim = HybridSimulator(plant, dt=scenario.dt, actuators=actuators)
    initial_capacity = {e: _initial_capacity(e, locked, scenario) for e in plant.elements}
    t0 = time.perf_counter()
    raw = sim.run(scenario.duration, storage, locked, controller, initial_capacity=initial_capacity,
                  initial_inputs={"pedal": pedal, "grade": scenario.grade})
    wall = time.perf_counter() - t0
    results = _tidy(raw, scenario, controller, name, plant)
    metrics = compute_metrics(
        results,
        vehicle_acceleration="a_vehicle",
        output_torque="tau_shaft",
        clutch_elements=tuple(e.removeprefix(GEARBOX_PREFIX) for e in plant.elements if e != LOCKUP),
        bounds=_bounds(scenario, plant),
    ).as_dict()
    return ShiftRun(scenario, results, metrics, raw, wall)


def _bounds(scenario: ShiftScenario, plant: HybridPlant) -> dict[str, tuple[float, float]]:
    """Limits the controller must respect: each clutch capacity within 0 .. its pack's maximum [N m],
    the torque intervention within 0 .. the engine torque [N m]."""
    out = {f"cap_{e.removeprefix(GEARBOX_PREFIX)}": (0.0, _pack(e).max_dynamic_torque * (1 + 1e-9))
           for e in plant.elements if e != LOCKUP}
    out["tau_int"] = (0.0, scenario.engine_torque)
    return out


def _tidy(raw: SimulationOutput, scenario: ShiftScenario, controller, name: str, plant: HybridPlant) -> Results:
    s = raw.signals
    p = scenario.params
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
    }
    units = {"w_engine_rpm": "rpm", "w_turbine_rpm": "rpm", "v_kmh": "km/h", "a_vehicle": "m/s^2",
             "tau_engine": "N m", "tau_shaft": "N m", "pedal": "-", "tau_int": "N m", "locked_count": "-"}
    for e in plant.elements:
        short = e.removeprefix(GEARBOX_PREFIX)
        signals[f"tau_{short}"] = s[f"e({e})"]
        signals[f"w_{short}"] = s[f"f({e})"]
        signals[f"cap_{short}"] = s[f"cap({e})"]
        signals[f"P_heat_{short}"] = s[f"e({e})"] * s[f"f({e})"]
        units.update({f"tau_{short}": "N m", f"w_{short}": "rad/s", f"cap_{short}": "N m", f"P_heat_{short}": "W"})
    phases = []
    log = getattr(controller, "log", None)
    if log is not None:
        phases = [(n, a, b) for n, a, b in log.intervals(raw.time[-1]) if n != "DONE"]
    switches = [dict(time=m.time, element=m.element.removeprefix(GEARBOX_PREFIX), old=m.old, new=m.new,
                     reason=m.reason) for m in raw.mode_switches]
    return Results(
        time=raw.time, signals=signals, units=units, mode_switches=switches, phases=phases,
        metadata={"scenario": f"{scenario.from_gear}->{scenario.to_gear}", "controller": name,
                  "energy_J": raw.energy, "friction": scenario.friction},
    )
